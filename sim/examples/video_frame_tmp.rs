fn main() {
    let a: Vec<String> = std::env::args().collect();
    let (mp4, k, out) = (&a[1], a[2].parse::<usize>().unwrap(), &a[3]);
    let dec = sim::video::encode::decode_frames(std::path::Path::new(mp4), k + 1).unwrap();
    dec[k.min(dec.len() - 1)].save_png(std::path::Path::new(out)).unwrap();
}
