// The paper's lit flags: every triangle that wins a sample of the light's buffer is lit.

// The ids drawn from the light, plus one (zero is "nothing").
@group(0) @binding(0) var drawn: texture_2d<u32>;
@group(0) @binding(1) var<storage, read_write> lit: array<u32>;

// One invocation a sample of the light's buffer: its winner is lit. Several samples may
// write the same flag; they all write 1.
@compute @workgroup_size(16, 16)
fn flag(@builtin(global_invocation_id) at: vec3<u32>) {
    let size = textureDimensions(drawn);
    if at.x >= size.x || at.y >= size.y {
        return;
    }
    let id = textureLoad(drawn, at.xy, 0).r;
    if id != 0u {
        lit[id - 1u] = 1u;
    }
}
