// Region pass (one sample per pixel): which named regions each pixel shows, and (compiled with MEASURE_TINT)
// what the tints added to its colour, so that every picture can report the mean colour of each region with
// and without its tint. surface.glsl and parts.glsl are prepended. Without MEASURE_TINT the pass reads only the
// region weights, the material and the lashes' card coordinates, and the linker drops every other varying: a
// lean pass for untinted frames. With
// it, the tints' change in diffuse light comes shaded per vertex (face.vert.glsl) and only the brow hair's
// share is evaluated per pixel. Against an untinted render the regions' untinted CIELAB agrees within 0.3
// (upper lids, under a whole-face tint; most regions within 0.1: tests/test_skin_render.py), as close as
// shading every pixel here came, in less time.

in vec3 v_rest;
flat in int v_material;
in float v_cavity;
in vec2 v_card;
in vec4 v_regions0;
in vec4 v_regions1;
in vec4 v_regions2;
#ifdef MEASURE_TINT
in vec3 v_tint_light;
#endif

layout(location = 0) out uint f_regions;      // bit r set: the pixel lies inside region r (weight > 0.5)
#ifdef MEASURE_TINT
layout(location = 1) out vec4 f_tint_added;   // linear colour the tints added here (rgb), 1 = face pixel
#endif

void main() {
    // the lash cards' dense inner part (where strands cover much of what lies behind) is left out of the
    // measurement (no region); beyond it what lies behind counts (the strands themselves are not evaluated
    // here: llvmpipe would run them for every pixel)
    if (v_material == LASH && v_card.y > 0.6) discard;
    uint bits = 0u;
    for (int r = 0; r < 4; ++r) {
        if (v_regions0[r] > 0.5) bits |= 1u << uint(r);
        if (v_regions1[r] > 0.5) bits |= 1u << uint(r + 4);
        if (v_regions2[r] > 0.5) bits |= 1u << uint(r + 8);
    }
    f_regions = v_material == SKIN ? bits : (v_material == EYE ? (1u << 15) : 0u);
#ifdef MEASURE_TINT
    // the tints' change shaded per vertex (the diffuse light is smooth), times what of it shows per pixel
    // (brow hair is not: its strands are finer than the mesh)
    vec3 added = vec3(0.0);
    if (v_material == SKIN && v_tint_light != vec3(0.0))
        added = v_tint_light * tint_share(brow_coverage(v_rest), v_cavity);
    f_tint_added = vec4(added, 1.0);
#endif
}
