//! The section part `extract` measures: texture extraction from cameras.

use super::*;

/// The report's section on texture extraction.
pub(super) fn extraction(d: &mut Doc, dir: &Path, r: &Results) -> Result<()> {
    let extract = &r.extract;
    // Texture extraction.
    d.line("## Texture extraction from cameras");
    d.line("");
    d.line(format!("Part `extract`: dan at paper scale ({}x{} textures), six frames of each motion rendered by `surfcast synth --cameras 16 --camera-size {}` (lit as captured), textures extracted by bake's `extract` and measured by `surfcast inspect --capture` against the true ones over the texels some camera sees; seconds per texture include reading the camera images. Targets: at least 30 dB from 8 cameras, under 1 s per texture.", extract.texture, extract.texture, extract.camera_size));
    d.line("");
    let xr = &extract.rows;
    let rows: Vec<Vec<String>> = xr
        .iter()
        .map(|x| {
            vec![
                format!("{}", x.cameras),
                format!("{}", x.best),
                format!("{:.2}", x.psnr_median_db),
                format!("{:.2}", x.psnr_worst_db),
                format!("{:.2} (max {:.2})", x.seconds_median, x.seconds_max),
                format!("{:.0}%", 100.0 * x.seen),
            ]
        })
        .collect();
    d.table(&["cameras", "blended per texel", "PSNR median, dB", "worst frame, dB", "seconds per texture", "texels seen"], &rows);
    let mut series: Vec<Series> = Vec::new();
    let mut bests: Vec<usize> = xr.iter().map(|x| x.best).collect();
    bests.sort_unstable();
    bests.dedup();
    for b in bests {
        series.push((format!("best {b}"), xr.iter().filter(|x| x.best == b).map(|x| (x.cameras as f64, x.psnr_median_db)).collect()));
    }
    plot::lines(
        &dir.join("extraction.png"),
        "Extracted texture PSNR against camera count (dan, 1024x1024)",
        "cameras",
        "PSNR over the texels seen (dB)",
        &series,
    )?;
    d.line("![PSNR against camera count](extraction.png)");
    d.line("");
    Ok(())
}
