//! Procedural motions: each a function from time to a pose. Loops close exactly (the pose one
//! frame after the last equals the first); one-shot motions start and end at the neutral pose,
//! so that different motions meet and a motion graph finds transitions between them.

use std::f32::consts::{PI, TAU};

use super::body::*;
use surfcast_rng::Rng;

/// What a motion does, with its parameters.
#[derive(Debug, Clone, Copy)]
pub enum Kind {
    Idle,
    /// Stride amplitude 0..1 (walk about 0.5, jog 1).
    Locomotion {
        vigour: f32,
    },
    /// Jump of height `h` metres covering `d` metres forward.
    Jump {
        h: f32,
        d: f32,
    },
    Hit,
    Stagger,
    Wave,
    Kick,
    /// Turn on the spot by `angle` radians.
    Turn {
        angle: f32,
    },
    /// A dance phrase from seeded figures; starts and ends neutral.
    Dance {
        seed: u64,
    },
}

fn smooth(t: f32) -> f32 {
    let t = t.clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// 0 -> 1 -> 0 over [a, b] with ramps of `r` at each end.
fn envelope(t: f32, a: f32, b: f32, r: f32) -> f32 {
    smooth((t - a) / r).min(smooth((b - t) / r))
}

/// Pose at time `t` (seconds) of a motion lasting `duration` seconds.
pub fn pose(kind: Kind, t: f32, duration: f32) -> Pose {
    let mut p = Pose::neutral();
    match kind {
        Kind::Idle => idle(&mut p, t, duration),
        Kind::Locomotion { vigour: v } => locomotion(&mut p, t, duration, v),
        Kind::Jump { h, d } => jump(&mut p, t, duration, h, d),
        Kind::Hit => hit(&mut p, t, duration),
        Kind::Stagger => stagger(&mut p, t, duration),
        Kind::Wave => wave(&mut p, t, duration),
        Kind::Kick => kick(&mut p, t, duration),
        Kind::Turn { angle } => turn(&mut p, t, duration, angle),
        Kind::Dance { seed } => dance(&mut p, seed, t, duration),
    }
    p
}

/// Breathing and a slow sway.
fn idle(p: &mut Pose, t: f32, duration: f32) {
    let phase = t / duration;

    let b = (TAU * 2.0 * phase).sin();
    let sway = (TAU * phase).sin();
    p.joints[CHEST][0] += 0.03 * b;
    p.joints[SPINE][2] += 0.025 * sway;
    p.joints[PELVIS][2] -= 0.02 * sway;
    p.root.x += 0.01 * sway;
    p.root.y -= 0.004 * (1.0 - b);
    p.joints[HEAD][1] += 0.15 * (TAU * phase + 0.5).sin();
    p.joints[L_SHOULDER][2] += 0.03 * b;
    p.joints[R_SHOULDER][2] -= 0.03 * b;
}

/// A walk or a run (`v`: its vigour, 0 to 1), one stride per cycle.
fn locomotion(p: &mut Pose, t: f32, duration: f32, v: f32) {
    let phase = t / duration;

    let a = TAU * phase;
    let s = a.sin();
    let swing = |x: f32| (0.5 + 0.5 * x).powf(1.5);
    p.joints[L_HIP][0] = -(0.25 + 0.3 * v) * s;
    p.joints[R_HIP][0] = (0.25 + 0.3 * v) * s;
    p.joints[L_KNEE][0] = 0.1 + (0.5 + 1.0 * v) * swing((a + 0.6).cos());
    p.joints[R_KNEE][0] = 0.1 + (0.5 + 1.0 * v) * swing(-(a + 0.6).cos());
    p.joints[L_ANKLE][0] = -0.15 * (a + 1.2).sin();
    p.joints[R_ANKLE][0] = 0.15 * (a + 1.2).sin();
    p.joints[L_SHOULDER][0] = (0.2 + 0.35 * v) * s;
    p.joints[R_SHOULDER][0] = -(0.2 + 0.35 * v) * s;
    p.joints[L_ELBOW][0] = -0.2 - 1.1 * v - 0.15 * s;
    p.joints[R_ELBOW][0] = -0.2 - 1.1 * v + 0.15 * s;
    p.joints[SPINE][0] = 0.05 + 0.1 * v;
    p.joints[PELVIS][1] = 0.08 * s;
    p.joints[CHEST][1] = -0.12 * s;
    p.root.y = -0.01 - 0.03 * v + (0.015 + 0.03 * v) * (2.0 * a).cos();
}

/// A jump of height `h` and length `d`: crouch, take-off, flight, landing.
fn jump(p: &mut Pose, t: f32, duration: f32, h: f32, d: f32) {
    let g = 9.81;
    let flight = 2.0 * (2.0 * h / g).sqrt();
    let t_push = 0.3 * duration - 0.3 * flight;
    let t_off = t_push + 0.1;
    let t_land = t_off + flight;
    // Crouch before take-off and after landing.
    let crouch = envelope(t, 0.05 * duration, t_off, 0.2 * duration) * 0.9 + envelope(t, t_land - 0.02, duration * 0.95, 0.12 * duration);
    let crouch = crouch.min(1.0);
    p.joints[L_HIP][0] -= 0.9 * crouch;
    p.joints[R_HIP][0] -= 0.9 * crouch;
    p.joints[L_KNEE][0] += 1.5 * crouch;
    p.joints[R_KNEE][0] += 1.5 * crouch;
    p.joints[L_ANKLE][0] -= 0.6 * crouch;
    p.joints[R_ANKLE][0] -= 0.6 * crouch;
    p.joints[SPINE][0] += 0.45 * crouch;
    p.root.y -= 0.22 * crouch;
    // Arms back in the crouch, up through the flight.
    let up = envelope(t, t_push, t_land + 0.1, 0.12);
    for sh in [L_SHOULDER, R_SHOULDER] {
        p.joints[sh][0] += 0.6 * crouch * (1.0 - up) - 2.2 * up * (h / 0.5).min(1.0);
    }
    if (t_off..t_land).contains(&t) {
        let u = (t - t_off) / flight;
        p.root.y += 4.0 * h * u * (1.0 - u);
        // Tuck the legs at the top.
        let tuck = (PI * u).sin();
        for (hip, knee) in [(L_HIP, L_KNEE), (R_HIP, R_KNEE)] {
            p.joints[hip][0] -= 0.5 * tuck;
            p.joints[knee][0] += 0.8 * tuck;
        }
    }
    p.root.z += d * smooth((t - t_off) / flight);
}

/// Recoil from a hit and recovery.
fn hit(p: &mut Pose, t: f32, duration: f32) {
    // Recoil and recovery in one smooth swing (a hit is fast, but a capture at 25 fps
    // sees it over several frames).
    let k = envelope(t, 0.05 * duration, 0.95 * duration, 0.3 * duration).min(1.0);
    let u = ((t / duration - 0.05) / 0.9).clamp(0.0, 1.0);
    let snap = (PI * u).sin().powi(2);
    p.joints[SPINE][0] -= 0.35 * snap + 0.1 * k;
    p.joints[CHEST][0] -= 0.2 * snap;
    p.joints[HEAD][0] -= 0.45 * snap;
    p.joints[HEAD][1] += 0.3 * snap;
    p.joints[L_SHOULDER][0] -= 0.8 * snap;
    p.joints[R_SHOULDER][0] -= 0.6 * snap;
    p.joints[L_SHOULDER][2] += 0.6 * snap;
    p.joints[R_SHOULDER][2] -= 0.7 * snap;
    p.joints[L_KNEE][0] += 0.4 * k;
    p.joints[R_KNEE][0] += 0.25 * k;
    p.joints[L_HIP][0] -= 0.2 * k;
    p.root.z -= 0.12 * k;
    p.root.y -= 0.05 * k;
}

/// A stagger, wobbling.
fn stagger(p: &mut Pose, t: f32, duration: f32) {
    let phase = t / duration;

    let k = envelope(t, 0.05 * duration, 0.95 * duration, 0.15 * duration);
    let wob = (TAU * 2.5 * phase).sin();
    p.joints[SPINE][2] += 0.3 * k * wob;
    p.joints[PELVIS][2] -= 0.15 * k * wob;
    p.root.x += 0.15 * k * wob;
    p.joints[L_HIP][2] += 0.25 * k * wob.max(0.0);
    p.joints[R_HIP][2] -= 0.25 * k * (-wob).max(0.0);
    p.joints[L_KNEE][0] += 0.4 * k * (0.5 + 0.5 * wob);
    p.joints[R_KNEE][0] += 0.4 * k * (0.5 - 0.5 * wob);
    p.joints[L_SHOULDER][2] += 0.9 * k * (0.5 + 0.5 * wob);
    p.joints[R_SHOULDER][2] -= 0.9 * k * (0.5 - 0.5 * wob);
    p.joints[HEAD][2] -= 0.3 * k * wob;
}

/// A wave of the right hand.
fn wave(p: &mut Pose, t: f32, duration: f32) {
    let phase = t / duration;

    let k = envelope(t, 0.05 * duration, 0.95 * duration, 0.2 * duration);
    p.joints[R_SHOULDER][2] -= 2.3 * k;
    p.joints[R_ELBOW][0] -= (0.9 + 0.45 * (TAU * 3.0 * phase).sin()) * k;
    p.joints[R_ELBOW][1] += 0.4 * k;
    p.joints[HEAD][1] -= 0.25 * k;
    p.joints[SPINE][2] += 0.06 * k;
}

/// A kick of the right leg.
fn kick(p: &mut Pose, t: f32, duration: f32) {
    let chamber = envelope(t, 0.15 * duration, 0.8 * duration, 0.15 * duration);
    let extend = envelope(t, 0.35 * duration, 0.65 * duration, 0.12 * duration);
    p.joints[R_HIP][0] -= 1.4 * chamber;
    p.joints[R_KNEE][0] += 1.7 * chamber * (1.0 - extend);
    p.joints[SPINE][0] -= 0.25 * chamber;
    p.joints[L_KNEE][0] += 0.2 * chamber;
    p.joints[L_SHOULDER][2] += 0.5 * chamber;
    p.joints[R_SHOULDER][2] -= 0.5 * chamber;
    p.joints[L_ELBOW][0] -= 1.0 * chamber;
    p.joints[R_ELBOW][0] -= 1.0 * chamber;
}

/// A turn on the spot by `angle`.
fn turn(p: &mut Pose, t: f32, duration: f32, angle: f32) {
    let phase = t / duration;

    p.root_yaw = angle * smooth(phase);
    let step = (TAU * 2.0 * phase).sin() * envelope(t, 0.0, duration, 0.2 * duration);
    p.joints[L_HIP][0] -= 0.35 * step.max(0.0);
    p.joints[L_KNEE][0] += 0.6 * step.max(0.0);
    p.joints[R_HIP][0] -= 0.35 * (-step).max(0.0);
    p.joints[R_KNEE][0] += 0.6 * (-step).max(0.0);
    p.joints[HEAD][1] += 0.3 * angle.signum() * envelope(t, 0.0, 0.6 * duration, 0.2 * duration);
}

/// A ballet phrase: a sequence of overlapping figures (plié, relevé, arabesque, pirouette,
/// port de bras, attitude, glissade), each with its own envelope, inside a neutral frame.
fn dance(p: &mut Pose, seed: u64, t: f32, duration: f32) {
    let mut rng = Rng::new(seed);
    let figures = 5 + (rng.next_u64() % 3) as usize;
    let lead = 1.2;
    let span = (duration - 2.0 * lead) / figures as f32;
    let neutral = Pose::neutral();
    let mut acc = neutral;
    for i in 0..figures {
        let kind = rng.next_u64() % 7;
        let side = if rng.next_u64().is_multiple_of(2) { 1.0 } else { -1.0 };
        let amp = rng.range(0.7, 1.0);
        let a = lead + i as f32 * span - 0.25 * span;
        let b = a + span * 1.5;
        let e = envelope(t, a.max(0.3), b.min(duration - 0.3), 0.35 * span);
        if e <= 0.0 {
            continue;
        }
        let u = ((t - a) / (b - a)).clamp(0.0, 1.0);
        let (hip, knee, ankle, sh, el, o_sh) = if side > 0.0 {
            (L_HIP, L_KNEE, L_ANKLE, L_SHOULDER, L_ELBOW, R_SHOULDER)
        } else {
            (R_HIP, R_KNEE, R_ANKLE, R_SHOULDER, R_ELBOW, L_SHOULDER)
        };
        let j = &mut acc.joints;
        let w = e * amp;
        match kind {
            0 => {
                // Plié: both knees bend, turned out, arms open.
                let k = (PI * 2.0 * u).sin().abs();
                for (h, kn, an) in [(L_HIP, L_KNEE, L_ANKLE), (R_HIP, R_KNEE, R_ANKLE)] {
                    j[h][0] -= 0.6 * k * w;
                    j[kn][0] += 1.2 * k * w;
                    j[an][0] -= 0.5 * k * w;
                }
                j[L_HIP][1] += 0.5 * w;
                j[R_HIP][1] -= 0.5 * w;
                acc.root.y -= 0.18 * k * w;
                j[L_SHOULDER][2] += 1.1 * w;
                j[R_SHOULDER][2] -= 1.1 * w;
            }
            1 => {
                // Relevé: rise on the toes, arms up.
                acc.root.y += 0.07 * w;
                j[L_ANKLE][0] += 0.7 * w;
                j[R_ANKLE][0] += 0.7 * w;
                j[L_SHOULDER][2] += 2.6 * w;
                j[R_SHOULDER][2] -= 2.6 * w;
                j[L_ELBOW][0] -= 0.4 * w;
                j[R_ELBOW][0] -= 0.4 * w;
            }
            2 => {
                // Arabesque: one leg back and up, torso forward, arms long.
                j[hip][0] += 1.3 * w;
                j[SPINE][0] += 0.5 * w;
                j[sh][0] -= 1.5 * w;
                j[o_sh][2] -= side * 1.4 * w;
            }
            3 => {
                // Pirouette: whole turns on one foot, the other in passé.
                let turns = 1.0 + (seed % 2) as f32;
                acc.root_yaw += side * TAU * turns * smooth((u - 0.2) / 0.6);
                j[hip][0] -= 1.1 * w;
                j[hip][2] += side * 0.7 * w;
                j[knee][0] += 2.0 * w;
                j[L_SHOULDER][0] -= 1.2 * w;
                j[R_SHOULDER][0] -= 1.2 * w;
                j[L_ELBOW][0] -= 1.0 * w;
                j[R_ELBOW][0] -= 1.0 * w;
                acc.root.y += 0.05 * w;
            }
            4 => {
                // Port de bras: arms sweep up and over.
                let s = (TAU * u).sin();
                j[L_SHOULDER][2] += (1.4 + 1.0 * s) * w;
                j[R_SHOULDER][2] -= (1.4 - 1.0 * s) * w;
                j[SPINE][2] += 0.25 * s * w;
                j[HEAD][1] += 0.4 * s * w;
            }
            5 => {
                // Attitude: leg raised behind with the knee bent.
                j[hip][0] += 1.0 * w;
                j[hip][2] += side * 0.3 * w;
                j[knee][0] += 1.4 * w;
                j[sh][2] += side * 2.5 * w;
                j[el][0] -= 0.6 * w;
            }
            _ => {
                // Glissade: a gliding step to the side and back.
                let s = (TAU * u).sin();
                acc.root.x += side * 0.25 * s * w;
                j[hip][2] += side * 0.5 * s.max(0.0) * w;
                j[ankle][0] += 0.5 * w;
                j[L_SHOULDER][2] += 0.8 * w;
                j[R_SHOULDER][2] -= 0.8 * w;
            }
        }
    }
    *p = acc;
}
