//! Which primitives of the mesh are drawn: cells by rows, and blocks drawn coarser at the
//! level of detail chosen for them.

use std::ops::Range;

use crate::accel::lod::Levels;
use crate::pipeline::mesh::Mesh;

/// Calls `draw(vertex indices, id)` for what is drawn of the cells in `rows` and `columns`
/// of the grid, row by row, so that neighbouring triangles share their vertices in cache:
/// blocks at their `levels` (every triangle without them), and a cell drawn whole for which
/// `skip_cell(its north-west vertex)` holds not at all. Column ranges must start on a block's
/// edge, so that each block is drawn once.
pub(super) fn for_each_primitive(
    mesh: &Mesh,
    rows: Range<usize>,
    columns: Range<usize>,
    levels: Option<&Levels>,
    skip_cell: impl Fn(usize) -> bool,
    mut draw: impl FnMut([u32; 3], u32),
) {
    let cells_x = mesh.cols.saturating_sub(1);
    for j in rows {
        for i in columns.clone() {
            if let Some(levels) = levels
                && let Some(block) = mesh.blocks().block_of_cell(i, j)
                && levels.is_coarse(block)
            {
                if mesh.blocks().origin(block) == (i, j) {
                    for (k, t) in mesh
                        .blocks()
                        .triangles(levels, block, mesh.cols)
                        .enumerate()
                    {
                        draw(t, mesh.block_primitive_id(block, k));
                    }
                }
                continue;
            }
            if skip_cell(j * mesh.cols + i) {
                continue;
            }
            let first_id = 2 * (j * cells_x + i);
            for (k, indices) in mesh.cell_triangles(i, j).into_iter().enumerate() {
                draw(indices, (first_id + k) as u32);
            }
        }
    }
}
