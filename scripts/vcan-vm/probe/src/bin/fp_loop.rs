//! A small floating-point workload like the plant's (RK4 on a damped, driven
//! oscillator with sin/exp) and an integer one of similar length; prints the time per
//! step of each so the VM's slowdown can be compared with the host's.
//! Usage: fp_loop [steps] (default 2_000_000)
use std::hint::black_box;
use std::time::Instant;

fn deriv(t: f64, x: f64, v: f64) -> (f64, f64) {
    let force = (3.0 * t).sin() * (-0.01 * t).exp();
    (v, force - 0.4 * v - 25.0 * x)
}

fn rk4(steps: u64) -> f64 {
    let h = 1e-4;
    let (mut t, mut x, mut v) = (0.0f64, 1.0f64, 0.0f64);
    for _ in 0..steps {
        let (k1x, k1v) = deriv(t, x, v);
        let (k2x, k2v) = deriv(t + h / 2.0, x + h / 2.0 * k1x, v + h / 2.0 * k1v);
        let (k3x, k3v) = deriv(t + h / 2.0, x + h / 2.0 * k2x, v + h / 2.0 * k2v);
        let (k4x, k4v) = deriv(t + h, x + h * k3x, v + h * k3v);
        x += h / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x);
        v += h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v);
        t += h;
        x = black_box(x);
    }
    x + v
}

fn xorshift(steps: u64) -> u64 {
    let mut s = 0x9E37_79B9_7F4A_7C15u64;
    let mut acc = 0u64;
    for _ in 0..steps * 16 {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        acc = acc.wrapping_add(black_box(s));
    }
    acc
}

fn main() {
    let steps: u64 = match std::env::args().nth(1) {
        None => 2_000_000,
        Some(arg) => match arg.parse() {
            Ok(n) if n > 0 => n,
            _ => {
                eprintln!("fp_loop: steps must be a positive integer, got {arg:?}");
                std::process::exit(2);
            }
        },
    };
    let t0 = Instant::now();
    let fp = rk4(steps);
    let fp_ns = t0.elapsed().as_nanos() as f64 / steps as f64;
    let t1 = Instant::now();
    let int = xorshift(steps);
    let int_ns = t1.elapsed().as_nanos() as f64 / steps as f64;
    println!("fp_ns_per_step={fp_ns:.1} int_ns_per_step={int_ns:.1} steps={steps} checksum={fp:.6e}/{int:x}");
}
