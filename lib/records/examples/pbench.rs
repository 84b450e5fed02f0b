use std::time::Instant;
fn main() {
    let fields: Vec<&[u8]> = vec![b"1765630000.001", b"-398", b"4973", b"-0.0015", b"0.9975", b"216", b"0", b"-401"];
    for f in &fields {
        let n = 20_000_000u64;
        let t = Instant::now();
        let mut acc = 0.0;
        for _ in 0..n {
            let b = std::hint::black_box(*f);
            acc += lexical_core::parse::<f64>(b).unwrap_or(0.0);
        }
        let lf = t.elapsed().as_nanos() as f64 / n as f64;
        let t = Instant::now();
        for _ in 0..n {
            let b = std::hint::black_box(*f);
            acc += lexical_core::parse::<i64>(b).map(|i| i as f64).unwrap_or(0.0);
        }
        let li = t.elapsed().as_nanos() as f64 / n as f64;
        let t = Instant::now();
        for _ in 0..n {
            let b = std::hint::black_box(*f);
            acc += std::str::from_utf8(b).ok().and_then(|s| s.parse::<f64>().ok()).unwrap_or(0.0);
        }
        let sf = t.elapsed().as_nanos() as f64 / n as f64;
        println!("{:>16} lexical f64 {lf:.1} ns, lexical i64 {li:.1} ns, std f64 {sf:.1} ns  {acc}", String::from_utf8_lossy(f));
    }
}
