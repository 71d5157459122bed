//! What several test files read of a render.

use demray::pipeline::eye_pass::GBuffer;

/// The indices of the pixels that show terrain all round them: the outline's take a share
/// of the sky.
pub fn inside_the_outline(gbuffer: &GBuffer) -> Vec<usize> {
    let (w, h) = (gbuffer.width as usize, gbuffer.height as usize);
    let seen = |x: usize, y: usize| gbuffer.texels[y * w + x].is_some();
    (1..h.saturating_sub(1))
        .flat_map(|y| (1..w.saturating_sub(1)).map(move |x| (x, y)))
        .filter(|&(x, y)| (y - 1..=y + 1).all(|j| (x - 1..=x + 1).all(|i| seen(i, j))))
        .map(|(x, y)| y * w + x)
        .collect()
}
