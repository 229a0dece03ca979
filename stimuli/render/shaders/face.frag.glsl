// Colour pass (multisampled): the face in linear light. surface.glsl, skin.glsl and parts.glsl are prepended.
// Compiled for the skin, and with PARTS and one of EYES, MOUTH (teeth, tongue, cavity) or LASHES for the parts. Alpha is the lashes'
// cover (they are drawn last, blended); everything else is opaque.

in vec3 v_world;
in vec3 v_normal;
in vec3 v_rest;
flat in int v_material;
in float v_cavity;
in float v_inner;
in vec4 v_tint;
in float v_lid;
in vec2 v_card;

out vec4 f_color;

void main() {
    int mat = v_material;
    vec3 n = normalize(v_normal);
    vec3 v = normalize(u_camera - v_world);
#ifdef PARTS
    // eyes, teeth, tongue and lashes: compiled and drawn apart from the skin (llvmpipe runs both sides of a
    // branch, so together each would pay for the other's shading)
    if (dot(n, v) < 0.0) n = -n;
    bool keep;
    Part p = part_at(mat, v_rest, v_world, v_card, keep);
#ifdef MOUTH
    if (!keep) discard;  // only the teeth leave gaps (the other parts' programs never discard)
#endif
    n = surface_normal(p.s, n, u_model_rotation);
    f_color = vec4(shade(p.s, n, v) + part_sheen(p.sheen, n, v), part_alpha(p.alpha, n, v));
#else
    Surface s = surface_at(mat, v_rest, v_cavity, v_inner, v_tint, v_lid);
    // (the wrinkle fetch and the footprint use derivatives: taken outside the material branch)
    float wrinkle = wrinkle_height();
    vec2 fw = fwidth(v_rest.xy);
    float footprint = max(fw.x, fw.y);
    if (mat == SKIN) skin_detail(s, v_rest, v_cavity, wrinkle, footprint);
    s.smooth_normal = n;
    n = wrinkle_normal(n, v_world, s.height);
    n = surface_normal(s, n, u_model_rotation);
    f_color = vec4(shade(s, n, v), 1.0);
#endif
}
