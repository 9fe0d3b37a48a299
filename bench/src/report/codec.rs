//! The sections part `codec` measures: geometry and textures.

use super::*;

/// The report's section on geometry.
pub(super) fn geometry(d: &mut Doc, dir: &Path, r: &Results) -> Result<()> {
    let codec = &r.codec;
    let web = &r.web;
    let web_row = |c: &str| web.rows.iter().find(|x| x.character == c);
    // Geometry.
    d.line("## Geometry");
    d.line("");
    d.line("Part `codec`. The baseline is what a glTF user would ship, computed here (`bench/baseline.mjs`) from the positions the bake reads (`surfcast inspect --positions`): each moved to its nearest grid point, each chunk of frames (16, each motion on its own) with its first frame whole and every later frame as its difference from the frame before, coded by meshoptimizer's vertex codec (npm `meshoptimizer`, `encodeVertexBuffer`, 8-byte vertices) and gzip (level 9). On the character's own grid its largest error is the bound, as surfcast's; on a 1 mm grid it is 0.5 mm along each axis (0.87 mm in space). Each capture baked at the 0.5 mm bound with `--texture-levels 64`; bits per position per frame.");
    d.line("");
    let rows: Vec<Vec<String>> = codec
        .geometry
        .iter()
        .map(|g| {
            vec![
                g.character.clone(),
                format!("{}", g.vertices),
                format!("{}", g.frames),
                format!("{:.2}", g.bpvf),
                format!("{:.2}", g.baseline_bpvf),
                format!("{:.3}", g.ratio()),
                format!("{:.2}", g.baseline_1mm_bpvf),
                format!("{:.3}", g.ratio_1mm()),
                format!("{:.2}", g.baseline_whole_frames_bpvf),
                format!("{:.3}", g.max_error_mm),
                format!("{:.3}", g.rms_error_mm),
                format!("{:.1}", g.bake_geometry_s),
            ]
        })
        .collect();
    d.table(
        &[
            "capture",
            "vertices",
            "frames",
            "surfcast",
            "baseline",
            "surfcast / baseline",
            "baseline, 1 mm grid",
            "surfcast / that",
            "baseline without frame differences",
            "max error, mm",
            "RMS error, mm",
            "geometry bake, s",
        ],
        &rows,
    );
    d.line("");
    d.line("dan at paper scale baked with `--max-error-mm B` and read back with `surfcast inspect --json --capture` (bits per vertex per frame, the largest and RMS error against the capture), and the baseline on the same grid:");
    d.line("");
    let curve = &codec.geometry_curve;
    let rows: Vec<Vec<String>> = curve
        .iter()
        .map(|p| {
            vec![
                json(&p.bound_mm),
                format!("{:.2}", p.bpvf),
                format!("{:.2}", p.baseline_bpvf),
                format!("{:.3}", p.max_error_mm),
                format!("{:.3}", p.rms_error_mm),
                mb(p.bytes as f64),
            ]
        })
        .collect();
    d.table(&["error bound, mm", "bits/vertex/frame", "baseline", "max error, mm", "RMS error, mm", "geometry MB"], &rows);
    plot::lines(
        &dir.join("geometry.png"),
        "Geometry rate against the largest error (dan, paper scale)",
        "max error (mm)",
        "bits per vertex per frame",
        &[
            ("surfcast".into(), curve.iter().map(|p| (p.max_error_mm, p.bpvf)).collect()),
            ("baseline (meshoptimizer, frame differences, gzip)".into(), curve.iter().map(|p| (p.bound_mm, p.baseline_bpvf)).collect()),
        ],
    )?;
    d.line("![bits per vertex per frame against the largest error](geometry.png)");
    d.line("");
    let mut rows = Vec::new();
    let wasm_rate = |c: &str| web_row(c).map_or("-".into(), |w| format!("{:.0}", w.decode_frames_per_s));
    for (name, v) in &codec.decode_native {
        rows.push(vec![name.clone(), format!("{}", v.vertices), format!("{:.0}", v.frames_per_s), wasm_rate(name)]);
    }
    d.line("Decoding speed, frames/s on one core: native `surfcast inspect --decode` (decode and dequantise every chunk, median of 5 runs), and the same character in Chromium's wasm (`decode_rate` in the bench build of the player, `pkg/bench/`, which also checks each chunk's CRC; part `web`). Target: at least 1000 frames/s for 5000 vertices.");
    d.line("");
    d.table(&["character", "vertices", "native", "wasm (Chromium)"], &rows);
    Ok(())
}

/// The report's section on textures.
pub(super) fn textures(d: &mut Doc, dir: &Path, r: &Results) -> Result<()> {
    let codec = &r.codec;
    // Textures.
    d.line("## Textures");
    d.line("");
    d.line(
        "Part `codec`: the clean dan at paper scale and a quarter of the capture-like dan (textures extracted from 8 noisy cameras), each baked with `--texture-codec C --texture-psnr-db T` (T of 38, 40 and 42 dB, and for AV1 37 dB too: its search holds the worst frame of whole sampled chunks to T, JPEG's the worst of five frames, so AV1's mean lands higher); every level's bytes per frame and PSNR against the capture's textures (mean, and the worst frame).",
    );
    d.line("");
    let characters = &codec.textures;
    let mut rows = Vec::new();
    for c in characters {
        for p in &c.points {
            rows.push(vec![
                c.character.clone(),
                p.codec.clone(),
                format!("{}", p.target_db),
                format!("{}", p.level),
                format!("{:.2}", p.bytes_per_frame / 1024.0),
                format!("{:.2}", p.psnr_db),
                format!("{:.2}", p.psnr_min_db),
            ]);
        }
    }
    d.table(&["character", "codec", "target dB", "level", "KiB per frame", "PSNR dB", "worst frame dB"], &rows);
    d.line("");
    d.line("AV1 against JPEG at equal PSNR (AV1's bytes interpolated at each JPEG point of 38 dB or more):");
    d.line("");
    let mut rows = Vec::new();
    for c in characters {
        for r in &c.equal_psnr {
            rows.push(vec![
                c.character.clone(),
                format!("{}", r.level),
                format!("{:.2}", r.psnr_db),
                format!("{:.2}", r.av1_bytes_per_frame / 1024.0),
                format!("{:.2}", r.jpeg_bytes_per_frame / 1024.0),
                format!("{:.3}", r.ratio),
            ]);
        }
    }
    d.table(&["character", "level", "PSNR dB", "AV1 KiB per frame", "JPEG KiB per frame", "AV1 / JPEG"], &rows);
    d.line("");
    let mut series = Vec::new();
    for c in characters {
        for codec in ["av1", "jpeg"] {
            let mut pts: Vec<(f64, f64)> =
                c.points.iter().filter(|p| p.codec == codec && p.level == 1024).map(|p| (p.bytes_per_frame / 1024.0, p.psnr_db)).collect();
            pts.sort_by(|a, b| a.0.total_cmp(&b.0));
            series.push((format!("{} {codec}", c.character), pts));
        }
    }
    plot::lines(
        &dir.join("textures.png"),
        "Top texture level (1024): bytes per frame against PSNR",
        "KiB per frame",
        "PSNR (dB)",
        &series,
    )?;
    d.line("![bytes per frame against PSNR](textures.png)");
    d.line("");
    if let Some(s) = &codec.sydney {
        d.line(format!(
            "sydney (the real capture, {} frames, {} vertices): max error {:.3} mm at the 0.5 mm bound, {:.2} bits/vertex/frame, texture PSNR {}.",
            s.frames,
            s.vertices,
            s.max_error_mm,
            s.bpvf,
            json(&s.psnr_db)
        ));
        d.line("");
    }
    Ok(())
}
