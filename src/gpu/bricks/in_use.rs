//! Which bricks a frame needs: those a visible sample lies in, those of a part.

use super::*;

/// Per brick of `layout`, whether a brick of the skip grid (`grid`, with the skip
/// `distances` of its last classification) within `reach` voxels of the brick's core holds a
/// sample the transfer function may show (distance 0): `reach` 0 for the samples of the core
/// alone, 1 to cover the central differences of shading around visible samples.
pub(crate) fn bricks_in_use(
    layout: &BrickLayout,
    grid: &crate::gpu::occupancy::BrickGrid,
    distances: &[u8],
    reach: u32,
) -> Vec<bool> {
    let e = grid.brick_size();
    let g = grid.dims();
    layout
        .bricks()
        .map(|b| {
            let range = |a: usize| {
                (b.lo[a].saturating_sub(reach) / e)..=((b.hi[a] + reach - 1) / e).min(g[a] - 1)
            };
            range(2).any(|z| {
                range(1).any(|y| {
                    range(0).any(|x| {
                        let i =
                            x as usize + g[0] as usize * (y as usize + g[1] as usize * z as usize);
                        distances.get(i).is_none_or(|&d| d == 0)
                    })
                })
            })
        })
        .collect()
}

/// Per brick of `layout`, whether it is drawn for the scene's part (every brick without one):
/// a brick whose core lies in the part is, one outside is not. Refused where the part needs
/// bricks the layout does not have (one texture, or a brick across the part's face), or where
/// a drawn brick's texture (core and apron) reaches voxels the volume does not hold.
pub(crate) fn bricks_in_part(
    layout: &BrickLayout,
    scene: &crate::scene::Scene,
) -> Result<Vec<bool>> {
    let Some(part) = scene.part() else {
        return Ok(vec![true; layout.len()]);
    };
    if layout.is_single() {
        return Err(Error::param(
            "part",
            format!(
                "drawing {part} alone needs the volume in bricks whose cores tile it: set \
                    Bricking::brick_size (--brick-size)"
            ),
        ));
    }
    let held = scene.volume().held();
    let dims = layout.dims();
    layout
        .bricks()
        .map(|b| {
            let core = crate::scene::volume::VoxelBox { lo: b.lo, hi: b.hi };
            if part.contains_box(&core) {
                let reach = core.grown(b.apron, dims);
                if !held.contains_box(&reach) {
                    return Err(Error::param(
                        "part",
                        format!(
                            "brick {:?} of {part} reads {reach} (its core and apron), but the \
                    volume holds only {held}",
                            b.index
                        ),
                    ));
                }
                Ok(true)
            } else if (0..3).any(|a| core.hi[a] <= part.lo[a] || core.lo[a] >= part.hi[a]) {
                Ok(false)
            } else {
                Err(Error::param(
                    "part",
                    format!(
                        "{part} cuts brick {:?} (voxels {:?}..{:?}): a part's faces must lie on \
                    the bricks' boundaries",
                        b.index, b.lo, b.hi
                    ),
                ))
            }
        })
        .collect()
}

/// Refuses a scene whose part, grown by `apron` voxels (what its samples, gradients and slabs
/// read), reaches voxels the volume does not hold.
pub(crate) fn check_part_held(scene: &crate::scene::Scene, apron: [u32; 3]) -> Result<()> {
    let Some(part) = scene.part() else {
        return Ok(());
    };
    let (held, reach) = (
        scene.volume().held(),
        part.grown(apron, scene.volume().dims()),
    );
    if held.contains_box(&reach) {
        return Ok(());
    }
    Err(Error::param(
        "part",
        format!("{part} reads {reach} (an apron of {apron:?}), but the volume holds only {held}"),
    ))
}
