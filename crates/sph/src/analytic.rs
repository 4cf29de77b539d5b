//! Analytic solutions used to validate the solver (docs/validation.md).

use std::f64::consts::PI;

/// Reverse Poiseuille flow started from rest: `u_x(y, t)` for half-width `H`, body force
/// `g` (`+g` on `[0, H)`, `-g` on `[H, 2H)`, periodic) and kinematic viscosity `nu`.
///
/// The series over odd `n`, `sum 4 g H^2/(nu pi^3 n^3) [1 - exp(-nu n^2 pi^2 t/H^2)]
/// sin(n pi y/H)`, is evaluated as the closed-form steady profile (the parabola
/// `g/(2 nu) y (H - y)` and its mirror) minus the decaying transient, summed until its
/// terms fall below 1e-17 of the steady peak: exact to round-off, and fast for t > 0.
pub fn reverse_poiseuille_ux(y: f64, t: f64, g: f64, nu: f64, half_width: f64) -> f64 {
    let h = half_width;
    if t <= 0.0 {
        return 0.0;
    }
    let yy = y.rem_euclid(2.0 * h);
    let steady = if yy < h {
        g / (2.0 * nu) * yy * (h - yy)
    } else {
        -g / (2.0 * nu) * (yy - h) * (2.0 * h - yy)
    };
    let scale = 4.0 * g * h * h / (nu * PI.powi(3));
    let peak = g * h * h / (8.0 * nu);
    let mut transient = 0.0;
    let mut n = 1.0f64;
    loop {
        let term = scale / n.powi(3) * (-nu * n * n * PI * PI * t / (h * h)).exp();
        if term.abs() < 1e-17 * peak.abs() || n > 2e6 {
            break;
        }
        transient += term * (n * PI * yy / h).sin();
        n += 2.0;
    }
    steady - transient
}

/// Plane Poiseuille flow between no-slip walls at `y = 0` and `y = H` started from rest by
/// the body force `g`: `u_x(y, t)`. It is the lower half of the reverse Poiseuille flow
/// ([`reverse_poiseuille_ux`] of half-width `H`), whose velocity vanishes at `y = 0` and
/// `y = H` by symmetry; `y` outside `[0, H]` gives 0.
pub fn channel_poiseuille_ux(y: f64, t: f64, g: f64, nu: f64, height: f64) -> f64 {
    if !(0.0..=height).contains(&y) {
        return 0.0;
    }
    reverse_poiseuille_ux(y, t, g, nu, height)
}

/// Plane Couette flow started from rest: the wall at `y = H` slides at `U` from `t = 0`,
/// the wall at `y = 0` is at rest. `u_x = U y/H + sum_n 2U (-1)^n/(n pi) sin(n pi y/H)
/// exp(-nu n^2 pi^2 t/H^2)`, summed until the terms fall below 1e-15 U (at `t = 0`, where
/// the series converges slowly, 0 inside the gap).
pub fn couette_ux(y: f64, t: f64, u: f64, nu: f64, height: f64) -> f64 {
    let h = height;
    if t <= 0.0 {
        return if y >= h { u } else { 0.0 };
    }
    let mut sum = u * y / h;
    let mut sign = -1.0;
    for k in 1..=2_000_000u32 {
        let n = f64::from(k);
        let decay = (-nu * n * n * PI * PI * t / (h * h)).exp();
        let term = 2.0 * u / (n * PI) * decay;
        if term.abs() < 1e-15 * u.abs() {
            break;
        }
        sum += sign * term * (n * PI * y / h).sin();
        sign = -sign;
    }
    sum
}

/// Mean kinetic energy per unit mass of the 2D Taylor-Green vortex,
/// `0.25 U^2 exp(2 b t)` with `b = -8 pi^2 nu` (unit box).
pub fn taylor_green_kinetic_energy(t: f64, amplitude: f64, nu: f64) -> f64 {
    let b = -8.0 * PI * PI * nu;
    0.25 * amplitude * amplitude * (2.0 * b * t).exp()
}

/// Taylor-Green velocity at `(x, y)` and time `t`.
pub fn taylor_green_velocity(x: f64, y: f64, t: f64, amplitude: f64, nu: f64) -> [f64; 2] {
    let decay = (-8.0 * PI * PI * nu * t).exp();
    [
        -amplitude * (2.0 * PI * x).cos() * (2.0 * PI * y).sin() * decay,
        amplitude * (2.0 * PI * x).sin() * (2.0 * PI * y).cos() * decay,
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rpf_series_matches_reference_values() {
        // docs/validation.md: u(0.5) = 0.100, 0.463, 0.769, 1.071, 1.241, 1.25 at
        // t = 0.1, 0.5, 1, 2, 5, inf; u(0.25) = 0.0978, 0.380, 0.598, 0.811, 0.931, 0.9375.
        let u = |y, t| reverse_poiseuille_ux(y, t, 1.0, 0.1, 1.0);
        for (t, a, b) in [
            (0.1, 0.100, 0.0978),
            (0.5, 0.463, 0.380),
            (1.0, 0.769, 0.598),
            (2.0, 1.071, 0.811),
            (5.0, 1.241, 0.931),
            (1e6, 1.25, 0.9375),
        ] {
            assert!((u(0.5, t) - a).abs() < 1.5e-3, "t {t}: {}", u(0.5, t));
            assert!((u(0.25, t) - b).abs() < 1.5e-3, "t {t}: {}", u(0.25, t));
        }
        // antisymmetric about y = 1 (the mirrored half channel)
        assert!((u(1.5, 2.0) + u(0.5, 2.0)).abs() < 1e-9);
    }

    #[test]
    fn rpf_closed_form_equals_the_raw_series() {
        // the series of docs/validation.md summed term by term (2e5 odd terms, error ~1e-11)
        let raw = |y: f64, t: f64| -> f64 {
            (0..200_000)
                .map(|k| (2 * k + 1) as f64)
                .map(|n| {
                    4.0 / (0.1 * PI.powi(3) * n.powi(3))
                        * (1.0 - (-0.1 * n * n * PI * PI * t).exp())
                        * (n * PI * y).sin()
                })
                .sum()
        };
        for &t in &[1e-3, 0.1, 1.0, 5.0, 50.0] {
            for &y in &[0.013, 0.25, 0.5, 0.97, 1.0, 1.3, 1.9, -0.2, 2.3] {
                let (a, b) = (reverse_poiseuille_ux(y, t, 1.0, 0.1, 1.0), raw(y, t));
                assert!((a - b).abs() < 1e-9, "y {y} t {t}: {a} vs {b}");
            }
        }
        assert_eq!(reverse_poiseuille_ux(0.5, 0.0, 1.0, 0.1, 1.0), 0.0);
    }

    #[test]
    fn couette_starts_at_rest_ends_linear_and_meets_both_walls() {
        let (u, nu, h) = (1.0, 0.1, 1.0);
        for t in [0.01, 0.3, 3.0] {
            assert!(couette_ux(0.0, t, u, nu, h).abs() < 1e-12);
            assert!((couette_ux(h, t, u, nu, h) - u).abs() < 1e-9);
        }
        // early: the gap's middle has not moved yet; late: the linear profile
        assert!(couette_ux(0.5, 0.01, u, nu, h).abs() < 1e-9);
        for y in [0.1, 0.5, 0.9] {
            assert!((couette_ux(y, 100.0, u, nu, h) - y).abs() < 1e-12);
        }
        // the heat equation: du/dt = nu d2u/dy2 by finite differences
        let (y, t, e) = (0.37, 0.4, 1e-4);
        let dt = (couette_ux(y, t + e, u, nu, h) - couette_ux(y, t - e, u, nu, h)) / (2.0 * e);
        let d2 = (couette_ux(y + e, t, u, nu, h) - 2.0 * couette_ux(y, t, u, nu, h)
            + couette_ux(y - e, t, u, nu, h))
            / (e * e);
        assert!((dt - nu * d2).abs() < 1e-5 * dt.abs().max(1.0), "{dt} {d2}");
    }

    #[test]
    fn the_channel_profile_is_the_lower_half_of_the_reverse_flow_and_vanishes_at_the_walls() {
        let (g, nu, h) = (0.8, 0.1, 1.0);
        for t in [0.1, 1.0, 50.0] {
            assert!(channel_poiseuille_ux(0.0, t, g, nu, h).abs() < 1e-12);
            assert!(channel_poiseuille_ux(h, t, g, nu, h).abs() < 1e-12);
        }
        // steady peak g H^2/(8 nu) = 1
        assert!((channel_poiseuille_ux(0.5, 200.0, g, nu, h) - 1.0).abs() < 1e-12);
        // early on the core accelerates freely: u = g t
        assert!((channel_poiseuille_ux(0.5, 0.01, g, nu, h) - 0.008).abs() < 1e-9);
    }

    #[test]
    fn taylor_green_energy_is_the_mean_of_the_field() {
        let (n, t, u0, nu) = (200, 0.3, 1.0, 0.01);
        let mut e = 0.0;
        for i in 0..n {
            for j in 0..n {
                let (x, y) = ((i as f64 + 0.5) / n as f64, (j as f64 + 0.5) / n as f64);
                let v = taylor_green_velocity(x, y, t, u0, nu);
                e += 0.5 * (v[0] * v[0] + v[1] * v[1]);
            }
        }
        e /= (n * n) as f64;
        assert!((e - taylor_green_kinetic_energy(t, u0, nu)).abs() < 1e-9);
    }
}
