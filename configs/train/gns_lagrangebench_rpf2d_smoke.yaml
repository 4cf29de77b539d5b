# A small GNS on the JAX-SPH RPF-2D run in LagrangeBench's layout (data/fixtures, a copy of
# data/fixtures; needs the hdf5 feature): a few minutes on a CPU, to try the pipeline on data
# written by other tools.
data:
  source: {format: lagrangebench, path: data/fixtures/lagrangebench_2D_RPF_3200_smoke}
  noise_std: 3.0e-4
model:
  latent: 64
  hidden_layers: 2
  processor: {kind: mixed, layers: 2, repeat: 2}
schedule:
  steps: 500
  checkpoint_every: 100
  log_every: 10
  validate_every: 250
  validation_steps: 10
seed: 0
