#version 300 es
// lls view: the maps' reflectance model per pixel (paper §9; eq. 1 for Ward, or GGX's or
// Beckmann's lobe: maps.json's "model", src/brdf/), the same computation as the CPU renderer
// (src/render/point.rs, render_point_lights), in f32, with the second specular lobe
// (rho_s2, alpha2: Maps::second_lobe, `lls fit --lobes 2`) where the maps have one. See
// src/view/mod.rs for the modes.
precision highp float;
precision highp int;
precision highp sampler2D;

// Maps (NEAREST, read with texelFetch): RGB32F or R32F.
uniform sampler2D uRhoD, uRhoS, uAlpha, uNormal, uDisp, uTrans, uResidual, uMask, uRhoS2, uAlpha2;
uniform bool uHasNormal, uHasDisp, uHasTrans, uHasSecond;
uniform int uModel;             // brdf::Model: 0 ward, 1 ggx, 2 beckmann
uniform ivec2 uSize;            // map width, height (pixels)

// The capture camera: centre (mm), rotation camera → world (columns: camera x, y, z), pinhole.
uniform vec3 uCamPos;
uniform mat3 uWorldFromCamera;
uniform float uFocal;
uniform vec2 uPrincipal;

// Rectified maps (Maps::rectified): texel size (mm) and the grid's world x0, z0 (mm).
uniform bool uRectified;
uniform vec3 uGrid;             // mm_per_px, x0_mm, z0_mm

// View: map coordinates of the canvas's top-left corner, canvas pixels per map pixel.
uniform vec2 uOrigin;
uniform float uZoom;
uniform float uCanvasHeight;

// Lighting.
uniform int uMode;              // 0 lit, 1 diffuse, 2 specular, 3 normals, 4 env; 10.. maps
uniform vec3 uLightPos;         // mm
uniform vec3 uIntensity;        // radiant intensity per channel (I)
uniform float uExposure;
uniform vec3 uSky, uGround;     // env mode radiances

// Display scales of the maps.
uniform float uScaleRhoD, uScaleRhoS, uScaleTrans, uScaleAlpha, uScaleResidual;
uniform vec2 uDispRange;        // min, max (mm)

out vec4 fragColor;

const float PI = 3.14159265358979;
const float ALPHA_MIN = 1e-3;   // brdf::ALPHA_MIN

float srgb1(float l) {
    l = clamp(l, 0.0, 1.0);
    return l <= 0.0031308 ? 12.92 * l : 1.055 * pow(l, 1.0 / 2.4) - 0.055;
}
vec3 srgb(vec3 l) { return vec3(srgb1(l.r), srgb1(l.g), srgb1(l.b)); }

// The specular lobe of eq. 1 for rho_s = 1 (brdf::ward_specular); tan²δ from |h × n|² / (h·n)²,
// which equals the CPU's (|h|² − (h·n)²)/(h·n)² without its cancellation in f32.
float wardSpecular(vec3 n, vec3 wi, vec3 wo, float alpha) {
    float ci = dot(n, wi), co = dot(n, wo);
    if (ci <= 0.0 || co <= 0.0) return 0.0;
    vec3 h = wi + wo;
    float hn = dot(h, n);
    if (hn <= 0.0) return 0.0;
    vec3 c = cross(h, n);
    float tan2 = max(dot(c, c) / (hn * hn), 0.0);
    float a = max(alpha, ALPHA_MIN);
    float e = tan2 / (a * a);
    if (e > 700.0) return 0.0;
    return exp(-e) / (4.0 * PI * a * a * sqrt(ci * co));
}

// GGX with the height-correlated Smith visibility (brdf::ggx::ggx_specular), F = 1.
float ggxSpecular(vec3 n, vec3 wi, vec3 wo, float alpha) {
    float ci = dot(n, wi), co = dot(n, wo);
    if (ci <= 0.0 || co <= 0.0) return 0.0;
    vec3 h = wi + wo;
    float hn = dot(h, n);
    if (hn <= 0.0) return 0.0;
    float ch = hn / length(h);
    float a2 = max(alpha, ALPHA_MIN) * max(alpha, ALPHA_MIN);
    float t = ch * ch * (a2 - 1.0) + 1.0;
    float d = a2 / (PI * t * t);
    float v = 0.5 / (co * sqrt(ci * ci * (1.0 - a2) + a2) + ci * sqrt(co * co * (1.0 - a2) + a2));
    return d * v;
}

// Smith's G1 for Beckmann, Walter et al.'s rational fit (brdf::beckmann::beckmann_g1).
float beckmannG1(float c, float a) {
    if (c >= 1.0) return 1.0;
    float b = 1.0 / (a * sqrt(max(1.0 - c * c, 0.0)) / c);
    return b >= 1.6 ? 1.0 : (3.535 * b + 2.181 * b * b) / (1.0 + 2.276 * b + 2.577 * b * b);
}

// Beckmann with Smith masking (brdf::beckmann::beckmann_specular).
float beckmannSpecular(vec3 n, vec3 wi, vec3 wo, float alpha) {
    float ci = dot(n, wi), co = dot(n, wo);
    if (ci <= 0.0 || co <= 0.0) return 0.0;
    vec3 h = wi + wo;
    float hn = dot(h, n);
    if (hn <= 0.0) return 0.0;
    vec3 c = cross(h, n);
    float tan2 = max(dot(c, c) / (hn * hn), 0.0);
    float a = max(alpha, ALPHA_MIN);
    float e = tan2 / (a * a);
    if (e > 700.0) return 0.0;
    float ch2 = hn * hn / dot(h, h);
    float d = exp(-e) / (PI * a * a * ch2 * ch2);
    return d * beckmannG1(ci, a) * beckmannG1(co, a) / (4.0 * ci * co);
}

// The maps' model's lobe for rho_s = 1 (brdf::specular).
float lobe(vec3 n, vec3 wi, vec3 wo, float alpha) {
    if (uModel == 1) return ggxSpecular(n, wi, wo, alpha);
    if (uModel == 2) return beckmannSpecular(n, wi, wo, alpha);
    return wardSpecular(n, wi, wo, alpha);
}

vec3 maskColour(uint m) {
    if (m == 0u) return vec3(1.0);
    uint bad = m & 23u; // mask::INVALID = 1 | 2 | 4 | 16
    if (bad == 0u) return vec3(235.0, 215.0, 245.0) / 255.0;
    if ((bad & 1u) != 0u) return vec3(230.0, 30.0, 30.0) / 255.0;
    if ((bad & 2u) != 0u) return vec3(245.0, 150.0, 20.0) / 255.0;
    if ((bad & 4u) != 0u) return vec3(30.0, 60.0, 220.0) / 255.0;
    return vec3(0.0);
}

void main() {
    vec2 canvas = vec2(gl_FragCoord.x, uCanvasHeight - gl_FragCoord.y); // top-down canvas pixels
    vec2 uv = uOrigin + canvas / uZoom;                                    // map coordinates
    ivec2 ij = ivec2(floor(uv));
    if (ij.x < 0 || ij.y < 0 || ij.x >= uSize.x || ij.y >= uSize.y) {
        fragColor = vec4(0.12, 0.12, 0.13, 1.0);
        return;
    }
    vec3 rhoD = texelFetch(uRhoD, ij, 0).rgb;
    vec3 rhoS = texelFetch(uRhoS, ij, 0).rgb;
    float alpha = texelFetch(uAlpha, ij, 0).r;
    vec3 n = uHasNormal ? texelFetch(uNormal, ij, 0).rgb : vec3(0.0, 1.0, 0.0);
    float d = uHasDisp ? texelFetch(uDisp, ij, 0).r : 0.0;
    vec3 trans = uHasTrans ? texelFetch(uTrans, ij, 0).rgb : vec3(0.0);
    // The second lobe (rho_s2 = 0: one lobe).
    vec3 rhoS2 = uHasSecond ? texelFetch(uRhoS2, ij, 0).rgb : vec3(0.0);
    float alpha2 = uHasSecond ? texelFetch(uAlpha2, ij, 0).r : 0.0;
    bool second = any(greaterThan(rhoS2, vec3(0.0)));

    // Map views.
    if (uMode >= 10) {
        vec3 c;
        if (uMode == 10) c = srgb(rhoD * uScaleRhoD);
        else if (uMode == 11) c = srgb(rhoS * uScaleRhoS);
        else if (uMode == 12) c = vec3(clamp(alpha * uScaleAlpha, 0.0, 1.0));
        else if (uMode == 13) c = vec3(clamp(uDispRange.y > uDispRange.x ? (d - uDispRange.x) / (uDispRange.y - uDispRange.x) : 0.5, 0.0, 1.0));
        else if (uMode == 14) c = srgb(trans * uScaleTrans);
        else if (uMode == 15) c = vec3(clamp(texelFetch(uResidual, ij, 0).r * uScaleResidual, 0.0, 1.0));
        else c = maskColour(uint(texelFetch(uMask, ij, 0).r + 0.5));
        fragColor = vec4(c, 1.0);
        return;
    }
    if (uMode == 3) { // normals, OpenGL tangent space (tangent +x, bitangent −z, normal +y)
        fragColor = vec4(clamp((vec3(n.x, -n.z, n.y) + 1.0) * 0.5, 0.0, 1.0), 1.0);
        return;
    }

    // The surface point seen by the pixel centre (Maps::surface_point): the camera ray meeting
    // y = d, or for rectified maps the texel's centre at height d, seen from straight above.
    vec2 px = vec2(ij) + 0.5;
    vec3 P, wo;
    if (uRectified) {
        P = vec3(uGrid.y + px.x * uGrid.x, d, uGrid.z + px.y * uGrid.x);
        wo = vec3(0.0, 1.0, 0.0);
    } else {
        vec3 dir = normalize(uWorldFromCamera * vec3((px - uPrincipal) / uFocal, 1.0));
        if (abs(dir.y) < 1e-12) { fragColor = vec4(0.0, 0.0, 0.0, 1.0); return; }
        float s = (d - uCamPos.y) / dir.y;
        if (s <= 0.0) { fragColor = vec4(0.0, 0.0, 0.0, 1.0); return; }
        P = uCamPos + dir * s;
        wo = normalize(uCamPos - P);
    }

    vec3 L = vec3(0.0);
    if (uMode == 4) { // built-in sky: constant sky above the horizon, constant ground below
        float ci = dot(n, wo);
        if (ci > 0.0) {
            L += rhoD * (uSky * (1.0 + n.y) + uGround * (1.0 - n.y)) * 0.5;
            vec3 r = reflect(-wo, n);
            float a = max(alpha, ALPHA_MIN);
            L += rhoS * mix(uGround, uSky, smoothstep(-a, a, r.y));
            if (second) {
                float a2 = max(alpha2, ALPHA_MIN);
                L += rhoS2 * mix(uGround, uSky, smoothstep(-a2, a2, r.y));
            }
        }
        L += trans * uGround;
    } else {
        vec3 toLight = uLightPos - P;
        float r2 = dot(toLight, toLight);
        if (r2 > 0.0) {
            vec3 wi = toLight / sqrt(r2);
            float ci = dot(n, wi);
            if (ci > 0.0 && dot(n, wo) > 0.0) {
                vec3 f = vec3(0.0);
                if (uMode != 2) f += rhoD / PI;
                if (uMode != 1) f += rhoS * lobe(n, wi, wo, alpha);
                if (uMode != 1 && second) f += rhoS2 * lobe(n, wi, wo, alpha2);
                L = f * uIntensity * ci / r2;
            }
        }
    }
    fragColor = vec4(srgb(L * uExposure), 1.0);
}
