//! `.npy` frames: `frame_NNNNN_x.npy` (n × 3 float32, m) and `frame_NNNNN_F.npy`
//! (n × 3 × 3 float32, row-major F = F_E, the elastic deformation gradient that carries the
//! grains' orientation and stretch for instancing), written with npyz.

use std::io::BufWriter;
use std::path::{Path, PathBuf};

use glam::{DMat3, DVec3};
use npyz::WriterBuilder;

fn write(path: &Path, shape: &[u64], values: impl Iterator<Item = f32>) -> std::io::Result<()> {
    let tmp = path.with_extension("npy.part");
    {
        let file = BufWriter::new(std::fs::File::create(&tmp)?);
        let mut w = npyz::WriteOptions::new()
            .default_dtype()
            .shape(shape)
            .writer(file)
            .begin_nd()?;
        w.extend(values)?;
        w.finish()?;
    }
    std::fs::rename(tmp, path)
}

/// Write frame `index` into `dir`; returns the two paths.
pub fn write_frame(
    dir: &Path,
    index: usize,
    x: &[DVec3],
    f: &[DMat3],
) -> std::io::Result<(PathBuf, PathBuf)> {
    let px = dir.join(format!("frame_{index:05}_x.npy"));
    let pf = dir.join(format!("frame_{index:05}_F.npy"));
    let n = x.len() as u64;
    write(
        &px,
        &[n, 3],
        x.iter().flat_map(|v| v.to_array()).map(|v| v as f32),
    )?;
    write(
        &pf,
        &[n, 3, 3],
        f.iter()
            .flat_map(|m| {
                let r = crate::math::rows(*m);
                [r[0], r[1], r[2]].into_iter().flatten()
            })
            .map(|v| v as f32),
    )?;
    Ok((px, pf))
}
