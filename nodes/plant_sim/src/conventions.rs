//! Sign conventions and units used everywhere in balancebot — the one place that states them.
//!
//! # Frame (REP-103)
//! The robot frame has `x` forward, `y` left, `z` up. Motion is planar (no yaw).
//!
//! | quantity | symbol | unit | positive means |
//! |---|---|---|---|
//! | wheel-axle position | `x` | m | forward of the start |
//! | wheel-axle velocity | `ẋ` | m/s | moving forward |
//! | body tilt from upright | `θ` | rad | the body leans **forward** (top ahead of the axle); this is the REP-103 pitch, a right-hand rotation about `+y` |
//! | tilt rate | `θ̇` | rad/s | tilting further forward |
//! | motor voltage | `V` | V | drives the wheels so the robot moves **forward** |
//! | body push | `F` | N | horizontal force on the body's centre of mass, forward |
//! | pitch torque | `τ` | N·m | external torque on the body about the axle, tipping it forward |
//!
//! The state vector is always `[x, ẋ, θ, θ̇]` in that order, and every `A`, `B`, `K` in the
//! project (and in `balancebot model` output) is written in this convention.
//!
//! # How the paper's coordinates map onto it
//! **Eq. 1–2 (nonlinear model).** The paper measures its angle `θₚ` from the *hanging* position,
//! with the body's centre of mass at `x + L·sin θₚ` (this is what the coupling terms of eq. 1–2
//! imply), so upright is `θₚ = π` and a small `θₚ − π > 0` is a *backward* lean. A positive `Vₐ`
//! accelerates `x` forward. Hence `θ = π − θₚ`, `x` and `V` unchanged.
//! A linearization written in the paper's tilt `φ = θₚ − π` (as eq. 3–4 are) becomes ours by
//! flipping the sign of the tilt rows and columns (`T = diag(1, 1, −1, −1)`, `A' = T·A·T`,
//! `B' = T·B`), which leaves the eigenvalues unchanged; `docs/model.md` gives it in ours.
//!
//! **Eq. 5 (the paper's linear model).** In eq. 5 a positive `Vₐ` gives `ẍ = −3.09·Vₐ`: the
//! voltage drives towards negative `x`, while `A₂₃ = +2.95` and `A₄₃ = +82.64` have the signs of
//! eq. 1–2 in the paper's tilt. Eq. 5 is eq. 1–2's structure with the direction of `x` reversed
//! (equivalently, with `θ` and `V` reversed: both readings give the same model). The plant keeps
//! the published matrices and maps `x = x₅`, `θ = −θ₅`, `V = −V₅` at its boundary
//! (`A' = T·A₅·T`, `B' = −T·B₅`), so that the derived model has the nonlinear model's sign
//! pattern: `B' = [0, +3.09, 0, +101.76]ᵀ` beside `[0, +0.242, 0, +4.884]ᵀ`.
//!
//! Consequences for Table 3:
//! - the PD law `V = −(Kp·θ + Kd·θ̇)` keeps its form (tilt and voltage both flip);
//! - the LQR row read as a gain, `V₅ = −K·x₅` with `K = (0.10, 0.38, 15.0, 1.00)`, becomes
//!   `V = −K'·x` with `K' = (−0.10, −0.38, 15.0, 1.00)`: the position gains change sign, because
//!   in eq. 5's coordinates the voltage drives against `x`. Read as diagonal weights `Q`, the row
//!   needs no change (a diagonal `Q` is invariant under `T`).
//!
//! # A sign the paper's model gets physically odd
//! In both of the paper's models a positive voltage tips the body *forward* (`B₄ > 0` here): the
//! motor's reaction torque on the body enters eq. 2 with the sign that outweighs the inertial
//! backward tip of an accelerating axle. A physical robot driven forward tips backward. We keep
//! the paper's sign so that the eigenvalues and gains match the published model (see
//! `docs/model.md`, section 2); a hardware bridge must calibrate its own motor polarity against this
//! convention (positive voltage = forward motion), which does not depend on that detail.
