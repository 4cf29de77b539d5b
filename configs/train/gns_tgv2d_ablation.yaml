# The ablation base of the training recipe (issue 11, point 3; docs/experiments.md): the
# shipped TGV recipe (gns_tgv2d.yaml: GNS-5-64, LagrangeBench's noise 3e-4, batch 1, the
# pushforward unrolls 0/1/2/3 at weights 18/2/1/1, Adam 5e-4 decaying by 0.1 per half run,
# a 200-step warm-up) on the half-resolution TGV family (625 particles), with the run
# compressed to 3,000 steps (the unrolls start at 4%, 60% and 80% of it, as in the shipped
# run). Each ablation changes one key of this file:
#   family configs/families/tgv2d_ablation.yaml --out data/tgv2d_ablation
#   scripts/ablations.sh
data:
  source: {format: mrflow, path: data/tgv2d_ablation}
  input_frames: 6
  batch_size: 1
  noise_std: 3.0e-4
  pushforward: {steps: [0, 120, 1800, 2400], unrolls: [0, 1, 2, 3], probs: [18, 2, 1, 1]}
model:
  latent: 64
  hidden_layers: 2
  processor: {kind: independent, layers: 5}
  decoder: {kind: mean}
optimizer:
  lr: 5.0e-4
  lr_final: 1.0e-6
  decay_rate: 0.1
  decay_steps: 1500
  warmup_steps: 200
schedule:
  steps: 3000
  checkpoint_every: 500
  log_every: 50
  validate_every: 1000
  validation_steps: 20
  validation_windows: 8
seed: 0
