// The refinement loop on the GPU (paper 2.6 with drawn bones): every iteration's perturbations, their
// forward kinematics, projection and bone table, and the choice of the next iterate, recorded for all
// iterations into one submit with score.wgsl's bones_main between them; one readback at the end.
//
// NumPy reference: src/armpose_gpu/matching/refinement.py (refine_bones: refine with a BoneScorer), whose
// perturbations, forward kinematics (model/pose.py), bones (matching/bone.py: _bone_world, the held
// visibility, bone_boxes) and acceptance rule this file follows step for step, in f32.
//
// Several starts (refine_loop.py run_starts): P poses refined side by side, each its own pair of arms in
// the state (chain a = 2 p + s: start p, arm s), its own held visibility, its candidates after the last
// start's; every chain's steps are those of a run of its start alone.
//
// Entry points:
//   perturb_main  candidate i of 2 P x 17 (chain a = i / 17, arm s = a % 2; k = i % 17: 0 the current pose, 1..8 the shoulder
//                 rotated about the sign combinations of its own axes, 9..16 the elbow by -4..-1, +1..+4
//                 elbow steps): its pose into `poses`, its bone in this view (3 visible stretches) and
//                 box into this view's `table` in bones_main's layout
//   choose_main   per arm (lane p for start p's two): a candidate's score is the mean of its eq.(2) over the
//                 views that see the arm (matching/multiview.py CombinedScorer); the first iteration
//                 takes the current pose's (kept in the arm's `start` too: the tracking score); the best
//                 perturbation is taken when it beats it by 1e-7, else the arm's steps shrink, and it
//                 stops below the smallest step
//
// A gated run (an arm's gate >= 0: tracking, refine_loop.py run_and_search) has a first pass that scores
// only the starts (perturb_main leaves the perturbations empty): the refinement goes on only when every
// gated arm's start is at most its gate, else every arm stops there unmoved, 0 iterations. The passes
// after it are the ungated run's, step for step.
//
// Several views: one LoopParams and one table per view (perturb_main and bones_main once per view),
// the state, the poses and the scores (view v's from the stride lp.views.w x v, where its bones_main writes
// them) shared.
//
// Bindings (group 0):
//   0  uniform            lp     : LoopParams (this view's camera and visibility, the body, the schedule)
//   1  storage            arms   : array<Arm>, the state of each chain, 2 per start (read and written)
//   2  storage            table  : array<vec4<i32>>, 5 per candidate: [box], [arm, R, 0, 0], 3 x segment
//   3  storage            poses  : array<vec4<f32>>, 2 per candidate: quaternion (w, x, y, z), (elbow, 0, 0, 0)
//   4  read-only storage  scores : array<f32>, bones_main's eq.(2) per candidate, view v's from lp.views.w x v
// Workgroup: 64 x 1 x 1; dispatch (ceil(2 P x 17 / 64), 1, 1) for perturb_main, (1, 1, 1) for choose_main.

struct LoopParams {
    cam0: vec4<f32>,        // the working camera's C (eq.(1)), row 0
    cam1: vec4<f32>,
    cam2: vec4<f32>,
    shoulder0: vec4<f32>,   // the left shoulder joint (world, xyz)
    shoulder1: vec4<f32>,   // the right
    lengths: vec4<f32>,     // upper arm, forearm, hand, 0
    bone: vec4<f32>,        // where the bone starts along the upper arm, how far short of the tips it ends
    steps: vec4<f32>,       // step_shrink, 0, 0, 0
    limits: vec4<f32>,      // elbow min, elbow max, 0, 0
    image: vec4<i32>,       // width, height, grade radius R, the starts P
    views: vec4<i32>,       // views, a bit per view that sees arm 0, the same for arm 1, the scores' stride per view
    vis: array<vec4<f32>, 6u * MAX_STARTS>,  // per start, arm and link (upper arm's skin, forearm, hand): t0, t1, hidden (1), 0
};

struct Arm {
    q: vec4<f32>,           // shoulder quaternion w, x, y, z
    e: vec4<f32>,           // elbow flexion, shoulder step, elbow step, best score
    flags: vec4<i32>,       // active, iterations done, rescore (the first iteration), moved (a step taken)
    start: vec4<f32>,       // the start's score (the tracking score), the gate (< 0: none): at most it the
                            // arm is tracked and a template search recorded after the loop skips it
                            // (score.wgsl main), above it no arm is refined; the smallest shoulder
                            // step (below it the arm stops: a fraction of its first), 0
    views: vec4<f32>,       // eq.(2) of the best pose so far in each of the first MAX_VIEW_SCORES views (the terms of
                            // e.w's mean; a view that does not see the arm scores the arm's bone
                            // against nothing there, which the host leaves out)
};

@group(0) @binding(0) var<uniform> lp: LoopParams;
@group(0) @binding(1) var<storage, read_write> arms: array<Arm>;
@group(0) @binding(2) var<storage, read_write> table: array<vec4<i32>>;
@group(0) @binding(3) var<storage, read_write> poses: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read> scores: array<f32>;

const PER_ARM: u32 = 17u;
const MAX_STARTS: u32 = 8u;  // the starts of one run: LoopParams.vis holds 3 links of 2 arms each
const EMPTY: f32 = -1.0e6;  // both ends of a hidden link (reference/bone.py EMPTY)
const MAX_VIEW_SCORES: u32 = 4u;  // the views whose eq.(2) an arm's state keeps (Arm.views)

fn qmul(a: vec4<f32>, b: vec4<f32>) -> vec4<f32> {
    return vec4<f32>(
        a.x * b.x - a.y * b.y - a.z * b.z - a.w * b.w,
        a.x * b.y + a.y * b.x + a.z * b.w - a.w * b.z,
        a.x * b.z - a.y * b.w + a.z * b.x + a.w * b.y,
        a.x * b.w + a.y * b.z - a.z * b.y + a.w * b.x,
    );
}

// R v for the unit quaternion q (w, x, y, z), as quaternion.to_matrix
fn rotate(q: vec4<f32>, v: vec3<f32>) -> vec3<f32> {
    let w = q.x;
    let x = q.y;
    let y = q.z;
    let z = q.w;
    let r0 = vec3<f32>(1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y));
    let r1 = vec3<f32>(2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x));
    let r2 = vec3<f32>(2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y));
    return vec3<f32>(dot(r0, v), dot(r1, v), dot(r2, v));
}

fn project(p: vec3<f32>) -> vec2<f32> {
    let h = vec4<f32>(p, 1.0);
    let z = dot(lp.cam2, h);
    return vec2<f32>(dot(lp.cam0, h), dot(lp.cam1, h)) / z;
}


@compute @workgroup_size(64, 1, 1)
fn perturb_main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= 2u * PER_ARM * u32(lp.image.w)) {
        return;
    }
    let a = i / PER_ARM;
    let s = a % 2u;
    let k = i % PER_ARM;
    let arm = arms[a];
    if (arm.flags.x == 0 || (k == 0u && arm.flags.z == 0) || (k > 0u && gated_start(arm))) {
        // an arm that stopped (or was never refined), the current pose once scored, and the
        // perturbations of a gated run's first pass (its starts only): an empty box, which bones_main
        // passes over (its score is not read)
        table[5u * i] = vec4<i32>(0, 0, 0, 0);
        table[5u * i + 1u] = vec4<i32>(i32(s), lp.image.z, 0, 0);
        return;
    }
    var q = arm.q;
    var flex = arm.e.x;
    if (k >= 1u && k <= 8u) {
        // SHOULDER_SIGNS: itertools.product((-1, 1), repeat=3), x the slowest
        let j = k - 1u;
        let signs = vec3<f32>(
            select(-1.0, 1.0, (j & 4u) != 0u), select(-1.0, 1.0, (j & 2u) != 0u), select(-1.0, 1.0, (j & 1u) != 0u)
        );
        let half = 0.5 * arm.e.y * sqrt(3.0);
        let rot = vec4<f32>(cos(half), sin(half) * signs / sqrt(3.0));
        q = normalize(qmul(q, rot));
        if (q.x < 0.0) {
            q = -q;
        }
    } else if (k >= 9u) {
        let j = i32(k) - 9;
        let step = select(f32(j) - 3.0, f32(j) - 4.0, j < 4);  // -4, -3, -2, -1, 1, 2, 3, 4
        flex = clamp(flex + arm.e.z * step, lp.limits.x, lp.limits.y);
    }
    poses[2u * i] = q;
    poses[2u * i + 1u] = vec4<f32>(flex, 0.0, 0.0, 0.0);
    // forward kinematics (model/pose.py) and the bone's four points (matching/bone.py _bone_world)
    let qn = normalize(q);
    var shoulder = lp.shoulder0.xyz;
    if (s == 1u) {
        shoulder = lp.shoulder1.xyz;
    }
    let upper = rotate(qn, vec3<f32>(0.0, -1.0, 0.0));
    let fore = rotate(qn, vec3<f32>(0.0, -cos(flex), sin(flex)));
    let elbow = shoulder + lp.lengths.x * upper;
    let wrist = elbow + lp.lengths.y * fore;
    let tip = wrist + lp.lengths.z * fore;
    var pts: array<vec3<f32>, 4>;
    pts[0] = shoulder + upper * lp.bone.x;
    pts[1] = elbow;
    pts[2] = wrist;
    pts[3] = tip - fore * lp.bone.y;
    let r = f32(lp.image.z) + 1.0;
    var lo = vec2<f32>(1.0e30, 1.0e30);
    var hi = vec2<f32>(-1.0e30, -1.0e30);
    var any_seen = false;
    for (var j = 0u; j < 3u; j = j + 1u) {
        let v = lp.vis[3u * a + j];
        var seg = vec4<f32>(EMPTY, EMPTY, EMPTY, EMPTY);
        if (v.z < 0.5) {
            let head = pts[j];
            let d = pts[j + 1u] - head;
            let p0 = project(head + d * v.x);
            let p1 = project(head + d * v.y);
            seg = vec4<f32>(p0, p1);
            lo = min(lo, min(p0, p1));
            hi = max(hi, max(p0, p1));
            any_seen = true;
        }
        table[5u * i + 2u + j] = bitcast<vec4<i32>>(seg);
    }
    // bone_boxes: every drawn end grown by R + 1, clipped to the image; empty when every link is hidden
    var box = vec4<i32>(0, 0, 0, 0);
    if (any_seen) {
        let b0 = floor(lo - r);
        let b1 = ceil(hi + r) + 1.0;
        box = vec4<i32>(
            clamp(i32(b0.x), 0, lp.image.x),
            clamp(i32(b0.y), 0, lp.image.y),
            clamp(i32(b1.x), 0, lp.image.x),
            clamp(i32(b1.y), 0, lp.image.y),
        );
    }
    table[5u * i] = box;
    table[5u * i + 1u] = vec4<i32>(i32(s), lp.image.z, 0, 0);
}

// candidate c's score: the mean of its eq.(2) over the views that see arm s (1 where none does)
fn mean_score(s: u32, c: u32) -> f32 {
    let stride = u32(lp.views.w);
    let sees = u32(select(lp.views.y, lp.views.z, s == 1u));
    var total = 0.0;
    var count = 0.0;
    for (var v = 0u; v < u32(lp.views.x); v = v + 1u) {
        if ((sees & (1u << v)) != 0u) {
            total = total + scores[stride * v + c];
            count = count + 1.0;
        }
    }
    if (count == 0.0) {
        return 1.0;
    }
    return total / count;
}

// candidate c's eq.(2) in each of the first MAX_VIEW_SCORES views (0 past the last)
fn view_scores(c: u32) -> vec4<f32> {
    var out = vec4<f32>(0.0);
    for (var v = 0u; v < min(u32(lp.views.x), MAX_VIEW_SCORES); v = v + 1u) {
        out[v] = scores[u32(lp.views.w) * v + c];
    }
    return out;
}

// a gated run's first pass (refine_loop.py run_and_search): only the arms' starts are scored
fn gated_start(arm: Arm) -> bool {
    return arm.flags.x != 0 && arm.flags.z != 0 && arm.start.y >= 0.0;
}

// one iteration's choice for chain a (arm a % 2): its start's score taken in the first, then the best
// perturbation when it beats the current score by 1e-7, else the steps shrink
fn choose(a: u32, state: Arm) -> Arm {
    var arm = state;
    if (arm.flags.x == 0) {
        return arm;
    }
    let s = a % 2u;
    let base = PER_ARM * a;
    if (arm.flags.z != 0) {
        arm.e.w = mean_score(s, base);
        arm.views = view_scores(base);
        arm.start.x = arm.e.w;
        arm.flags.z = 0;
    }
    var k = 1u;
    var lowest = mean_score(s, base + 1u);
    for (var j = 2u; j < PER_ARM; j = j + 1u) {
        let v = mean_score(s, base + j);
        if (v < lowest) {
            lowest = v;
            k = j;
        }
    }
    arm.flags.y = arm.flags.y + 1;
    if (lowest < arm.e.w - 1.0e-7) {
        arm.e.w = lowest;
        arm.views = view_scores(base + k);
        arm.q = poses[2u * (base + k)];
        arm.e.x = poses[2u * (base + k) + 1u].x;
        arm.flags.w = 1;
    } else {
        arm.e.y = arm.e.y * lp.steps.x;
        arm.e.z = arm.e.z * lp.steps.x;
        if (arm.e.y < arm.start.z) {
            arm.flags.x = 0;
        }
    }
    return arm;
}

@compute @workgroup_size(64, 1, 1)
fn choose_main(@builtin(local_invocation_id) lid: vec3<u32>) {
    // lane p for start p's two arms: a gated start decides for both
    let p = lid.x;
    if (p >= u32(lp.image.w)) {
        return;
    }
    let c0 = 2u * p;
    let c1 = c0 + 1u;
    var a0 = arms[c0];
    var a1 = arms[c1];
    let g0 = gated_start(a0);
    let g1 = gated_start(a1);
    if (g0 || g1) {
        // the starts' scores (the tracking scores); the refinement goes on only when every gated arm
        // is tracked (at most its gate), else every arm stops here unmoved, to be refined from the
        // start the search gives (which the other arm's occlusion depends on)
        var fails = false;
        if (g0) {
            a0.e.w = mean_score(0u, PER_ARM * c0);
            a0.views = view_scores(PER_ARM * c0);
            a0.start.x = a0.e.w;
            a0.flags.z = 0;
            fails = fails || a0.start.x > a0.start.y;
        }
        if (g1) {
            a1.e.w = mean_score(1u, PER_ARM * c1);
            a1.views = view_scores(PER_ARM * c1);
            a1.start.x = a1.e.w;
            a1.flags.z = 0;
            fails = fails || a1.start.x > a1.start.y;
        }
        if (fails) {
            a0.flags.x = 0;
            a1.flags.x = 0;
        }
    } else {
        a0 = choose(c0, a0);
        a1 = choose(c1, a1);
    }
    arms[c0] = a0;
    arms[c1] = a1;
}
