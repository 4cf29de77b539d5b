//! A Verlet neighbour list: every pair within the interaction reach plus a skin, rebuilt
//! only when particles moved far enough that a pair inside the reach could be missing.
//! Both solvers keep theirs with it (one radius, or a radius per particle).

use mrflow_graphs::{NeighborList, PeriodicBox};

use crate::SphError;

/// A neighbour list with a skin, kept valid across steps.
#[derive(Clone, Debug)]
pub struct VerletList {
    /// The current list (CSR by receiver, no self edges).
    pub list: NeighborList,
    /// Incremented at every rebuild, so engines can cache device copies.
    pub generation: u64,
    /// Number of rebuilds so far.
    pub rebuilds: u64,
    /// Positions at the last rebuild.
    reference: Vec<f64>,
    skin: f64,
    geometry: PeriodicBox,
}

impl VerletList {
    /// A list built by `build` (which lists the pairs within reach + `skin` of
    /// `positions`).
    ///
    /// # Errors
    /// Whatever `build` returns.
    pub fn new(
        positions: &[f64],
        geometry: PeriodicBox,
        skin: f64,
        build: impl FnOnce() -> Result<NeighborList, SphError>,
    ) -> Result<Self, SphError> {
        Ok(Self {
            list: build()?,
            generation: 0,
            rebuilds: 0,
            reference: positions.to_vec(),
            skin,
            geometry,
        })
    }

    /// The skin.
    pub fn skin(&self) -> f64 {
        self.skin
    }

    /// Whether a step that moves particles by at most `margin` beyond `positions` could
    /// bring an unlisted pair within reach: `2 (max displacement + margin) > skin`, the
    /// displacement measured from the last rebuild (minimum image).
    pub fn is_stale(&self, positions: &[f64], margin: f64) -> bool {
        let dim = self.geometry.dim();
        if positions.len() != self.reference.len() {
            return true;
        }
        let mut d = [0.0; 3];
        let mut max2: f64 = 0.0;
        for (a, b) in positions
            .chunks_exact(dim)
            .zip(self.reference.chunks_exact(dim))
        {
            self.geometry.displacement(a, b, &mut d[..dim]);
            max2 = max2.max(d[..dim].iter().map(|x| x * x).sum());
        }
        2.0 * (max2.sqrt() + margin) > self.skin
    }

    /// Rebuilds with `build` when [`is_stale`](Self::is_stale) (or `force`); returns
    /// whether it rebuilt.
    ///
    /// # Errors
    /// Whatever `build` returns.
    pub fn update(
        &mut self,
        positions: &[f64],
        margin: f64,
        force: bool,
        build: impl FnOnce() -> Result<NeighborList, SphError>,
    ) -> Result<bool, SphError> {
        if !force && !self.is_stale(positions, margin) {
            return Ok(false);
        }
        self.list = build()?;
        self.reference.clear();
        self.reference.extend_from_slice(positions);
        self.generation += 1;
        self.rebuilds += 1;
        Ok(true)
    }
}
