fn main() {
    let a: Vec<String> = std::env::args().collect();
    let (mp4, png, k) = (&a[1], &a[2], a[3].parse::<usize>().unwrap());
    let dec = sim::video::encode::decode_frames(std::path::Path::new(mp4), k + 1).unwrap();
    let img = image::open(png).unwrap().to_rgb8();
    println!("frame {k}: PSNR {:.2} dB", sim::video::encode::psnr(&dec[k].rgb, img.as_raw()));
}
