// armpose-gpu's live page: the status bar, the views, the controls, the plots of the angles.
// Everything it loads comes from the server that served it (no CDN): uPlot is vendored in /static.
"use strict";
(() => {
  const TOKEN_KEY = "armpose-gpu-token";
  const WINDOW_S = 20;  // the plots show the last WINDOW_S seconds
  const $ = (id) => document.getElementById(id);
  const given = new URLSearchParams(location.search).get("token");
  if (given) sessionStorage.setItem(TOKEN_KEY, given);
  let token = sessionStorage.getItem(TOKEN_KEY) || "";
  let needToken = false, started = false;
  const tq = () => (token ? "token=" + encodeURIComponent(token) : "");
  window.armposeToken = () => token;  // the body-fit panel asks for it too
  // how often the page took a result and redrew its plots (tools/bench_page.py reads them)
  const counts = window.armposeCounts = {messages: 0, redraws: 0};

  // -- requests: the token as a bearer header; a 401 asks for it ----------------------------------
  async function api(path, opts = {}) {
    const headers = Object.assign({}, opts.headers || {});
    if (token) headers.Authorization = "Bearer " + token;
    const r = await fetch(path, Object.assign({}, opts, {headers}));
    if (r.status === 401) {
      askToken(token ? "that token was refused: try again" : "");
      throw new Error("a token is needed");
    }
    return r;
  }
  function askToken(message) {
    needToken = true;
    notice("Enter the server's token to see the stream.", false);
    $("tokenform").hidden = false;
    $("tokenerror").textContent = message;
    $("tokeninput").focus();
  }
  $("tokenform").onsubmit = (ev) => {
    ev.preventDefault();
    token = $("tokeninput").value.trim();
    sessionStorage.setItem(TOKEN_KEY, token);  // remembered for this tab's session, not beyond
    needToken = false;
    $("tokenform").hidden = true;
    start();
  };

  function notice(text, error) {
    const n = $("notice");
    n.hidden = !text;
    n.textContent = text || "";
    n.className = error ? "error" : "";
  }

  // -- the status bar, from /health (no token needed) and /metrics -------------------------------
  const lat = [];
  function median(a) {
    if (!a.length) return NaN;
    const s = a.slice().sort((x, y) => x - y);
    return s[s.length >> 1];
  }
  function showStatus(h, m) {
    const dot = $("dot");
    if (!h) {
      dot.className = "dot down";
      $("status").textContent = "server unreachable";
      notice("The server does not answer: is armpose-gpu serve still running? Retrying every second.", true);
      return;
    }
    const waiting = (h.matcher || "").startsWith("waiting for a background");
    const src = h.source;
    dot.className = "dot " + (h.status === "ok" && !waiting ? "ok" : src === "ok" ? "degraded" : "down");
    $("status").textContent = src !== "ok" ? "source " + src
      : waiting ? "waiting for a background" : h.status === "ok" ? "running" : "degraded: " + h.matcher;
    const parts = [`${h.fps.toFixed(1)} results/s (frames matched per second, over the last 60)`];
    if (m) parts.push(`${m.frames_processed} processed, ${m.frames_dropped} dropped by the source`);
    const l = median(lat);
    if (isFinite(l)) parts.push(`latency ${l.toFixed(0)} ms (capture to this page, median)`);
    $("stats").textContent = parts.join("  \u00b7  ");
    if (needToken) notice("Enter the server's token to see the stream.", false);
    else if (src !== "ok") notice(`The camera is ${src}${h.source_error ? ": " + h.source_error : ""}. ` +
      "The server reconnects it by itself; if this stays, check the camera's cable or the stream's address.", true);
    else if (waiting) notice("No background yet: press Capture background and step out of the camera's view " +
      "during the countdown. Matching starts once there is one.", false);
    else if (h.scene && h.scene.hint) notice(h.scene.hint, false);
    else notice("");
  }
  async function poll() {
    let h = null, m = null;
    try { h = await (await fetch("/health")).json(); } catch (e) { /* unreachable */ }
    if (h && !needToken) { try { m = await (await api("/metrics")).json(); } catch (e) { /* token */ } }
    showStatus(h, m);
    setTimeout(poll, 1000);
  }

  // -- the views: each camera's overlay, a placeholder until its first frame ----------------------
  function addView(v) {
    const fig = document.createElement("figure");
    const img = document.createElement("img");
    img.id = "view" + v;
    img.alt = (VIEWS > 1 ? "camera " + v : "the camera image") + " with the fitted arms";
    img.hidden = true;
    const empty = document.createElement("div");
    empty.className = "empty";
    empty.textContent = "no frame yet";
    const cap = document.createElement("figcaption");
    cap.textContent = VIEWS > 1 ? "view " + v : "camera";
    fig.append(img, empty, cap);
    $("views").appendChild(fig);
    const refresh = () => {
      if (needToken) { setTimeout(refresh, 500); return; }
      const next = new Image();
      next.onload = () => { img.src = next.src; img.hidden = false; empty.hidden = true; setTimeout(refresh, 100); };
      next.onerror = () => { setTimeout(refresh, 500); };
      next.src = "/overlay.jpg?" + (VIEWS > 1 ? "view=" + v + "&" : "") + tq() + "&t=" + Date.now();
    };
    refresh();
  }

  // -- the plots: both arms' angles over the last WINDOW_S seconds ---------------------------------
  const CHARTS = [
    ["flexion", "elbow flexion (deg)"],
    ["elevation", "shoulder elevation (deg)"],
    ["azimuth", "shoulder azimuth (deg)"],
    ["twist", "shoulder twist (deg)"],
  ];
  const series = {t: []};
  for (const [key] of CHARTS) series[key] = [[], []];
  const plots = [];
  let t0 = null, dirty = false;
  function makePlots() {
    const width = Math.max(280, $("plots").clientWidth || 400);
    for (const [key, title] of CHARTS) {
      const div = document.createElement("div");
      div.className = "plot";
      div.id = "plot-" + key;
      $("plots").appendChild(div);
      plots.push([key, new uPlot({
        title, width, height: 120,
        scales: {x: {time: false}},
        series: [
          {label: "s"},
          {label: "left", stroke: "#ff5050", width: 1.5, spanGaps: false},
          {label: "right", stroke: "#50dc50", width: 1.5, spanGaps: false},
        ],
        axes: [
          {stroke: "#999", grid: {stroke: "#2a2a2a"}, ticks: {stroke: "#333"}},
          {stroke: "#999", grid: {stroke: "#2a2a2a"}, ticks: {stroke: "#333"}, size: 40, space: 18},
        ],
        legend: {show: false},  // one legend for all four, above them
      }, [[], [], []], div)]);
    }
  }
  function addSample(r) {
    const t = r.timestamp;
    if (t0 === null) t0 = t;
    series.t.push(t - t0);
    const a = r.angles_deg || {};
    for (const [key] of CHARTS) {
      ["left", "right"].forEach((side, s) => {
        const v = a[side] ? a[side][key] : null;
        series[key][s].push(v === undefined ? null : v);
      });
    }
    while (series.t.length && series.t[series.t.length - 1] - series.t[0] > WINDOW_S) {
      series.t.shift();
      for (const [key] of CHARTS) { series[key][0].shift(); series[key][1].shift(); }
    }
    dirty = true;
  }
  function draw() {
    if (dirty) {  // once per display frame at most, and only with new results: every result when they are fewer
      for (const [key, plot] of plots) plot.setData([series.t, series[key][0], series[key][1]]);
      dirty = false;
      counts.redraws++;
    }
    requestAnimationFrame(draw);
  }

  function showAngles(r) {
    const arm = (side) => {
      const a = r[side], g = (r.angles_deg || {})[side];
      if (!a.found || !g) return `${side.padEnd(5)} ${a.status}`;
      const f = (v) => (v === null ? "   -  " : v.toFixed(1).padStart(6));
      return `${side.padEnd(5)} elbow ${f(g.flexion)}  elevation ${f(g.elevation)}  azimuth ${f(g.azimuth)}` +
        `  twist ${f(g.twist)} deg  (confidence ${a.confidence === undefined ? "-" : a.confidence.toFixed(2)})`;
    };
    $("angles").innerHTML = `frame ${r.frame}${VIEWS > 1 ? ", skew " + r.skew_ms.toFixed(1) + " ms" : ""}\n` +
      `<span class="left">${arm("left")}</span>\n<span class="right">${arm("right")}</span>`;
  }

  // -- the 3D view: torso, head and both arms in the world frame, the camera(s) drawn ---------------
  const view3d = {arms: null, ready: false};
  async function make3d() {
    const div = $("view3d");
    let geometry = null;
    while (!geometry) {  // the cameras are known once there is a background
      try {
        const r = await api("/scene");
        if (r.ok) geometry = await r.json();
      } catch (e) { /* the token */ }
      if (!geometry) await new Promise((ok) => setTimeout(ok, 1000));
    }
    let renderer;
    try {
      renderer = new THREE.WebGLRenderer({antialias: true, preserveDrawingBuffer: true});
    } catch (e) {
      div.innerHTML = '<div class="empty">The 3D view needs WebGL, which this browser does not offer.</div>';
      return;
    }
    const w = div.clientWidth || 400, h = div.clientHeight || 320;
    renderer.setSize(w, h);
    renderer.setClearColor(0x0c0c0c);
    div.appendChild(renderer.domElement);
    const scene = new THREE.Scene();
    scene.add(new THREE.AmbientLight(0xffffff, 0.6));
    const sun = new THREE.DirectionalLight(0xffffff, 0.9);
    sun.position.set(1, 2, 3);
    scene.add(sun);
    const b = geometry.body;
    const grid = new THREE.GridHelper(4, 16, 0x444444, 0x262626);
    grid.position.y = -1.0;  // about the floor, a metre below the waist
    scene.add(grid);
    const grey = new THREE.MeshLambertMaterial({color: 0x777777});
    const torso = new THREE.Mesh(new THREE.BoxGeometry(b.torso_width, b.torso_top + b.shoulder_height + b.torso_bottom,
      b.torso_depth), grey);
    torso.position.set(0, (b.shoulder_height + b.torso_top - b.torso_bottom) / 2, 0);
    scene.add(torso);
    const head = new THREE.Mesh(new THREE.SphereGeometry(b.head_width / 2, 20, 14), grey);
    head.position.set(...b.head_centre);
    head.scale.y = b.head_height / b.head_width;
    scene.add(head);
    // the cameras: a small pyramid each, apex at the centre, opening along the view
    for (const c of geometry.cameras) {
      const at = (f, r, d) => c.center.map((v, k) => v + f * c.forward[k] + r * c.right[k] + d * c.down[k]);
      const corners = [at(0.3, -0.2, -0.15), at(0.3, 0.2, -0.15), at(0.3, 0.2, 0.15), at(0.3, -0.2, 0.15)];
      const pts = [];
      for (let i = 0; i < 4; i++) pts.push(c.center, corners[i], corners[i], corners[(i + 1) % 4]);
      const g = new THREE.BufferGeometry();
      g.setAttribute("position", new THREE.Float32BufferAttribute(pts.flat(), 3));
      scene.add(new THREE.LineSegments(g, new THREE.LineBasicMaterial({color: 0x6aa0ff})));
    }
    // the arms: three links each, placed every frame
    const colours = [0xff5050, 0x50dc50];
    const radii = [b.upper_arm_radius, b.forearm_radius, b.hand_radius];
    view3d.arms = colours.map((colour) => {
      const mat = new THREE.MeshLambertMaterial({color: colour});
      return radii.map((r) => {
        const m = new THREE.Mesh(new THREE.CylinderGeometry(r, r, 1, 12), mat);
        m.visible = false;
        scene.add(m);
        return m;
      });
    });
    const cam = new THREE.PerspectiveCamera(40, w / h, 0.05, 50);
    // from the side and above, looking between the subject and the cameras: both in view
    const c0 = geometry.cameras[0];
    const mid = [c0.center[0] / 2, (b.shoulder_height + c0.center[1]) / 2, c0.center[2] / 2];
    const reach = Math.max(2.5, Math.hypot(...c0.center));
    cam.position.set(mid[0] + 1.1 * reach, mid[1] + 0.5 * reach, mid[2] + 0.2 * reach);
    const controls = new THREE.OrbitControls(cam, renderer.domElement);
    controls.target.set(...mid);
    controls.update();
    const up = new THREE.Vector3(0, 1, 0);
    view3d.place = (r) => {
      ["left", "right"].forEach((side, s) => {
        const a = r[side], j = a.joints3d || {};
        const names = ["shoulder", "elbow", "wrist", "hand_tip"];
        view3d.arms[s].forEach((m, k) => {
          const p = j[names[k]], q = j[names[k + 1]];
          m.visible = !!(a.found && p && q);
          if (!m.visible) return;
          const from = new THREE.Vector3(...p), to = new THREE.Vector3(...q);
          const d = to.clone().sub(from);
          m.position.copy(from.clone().add(to).multiplyScalar(0.5));
          m.scale.set(1, d.length(), 1);
          m.quaternion.setFromUnitVectors(up, d.normalize());
        });
      });
      view3d.dirty = true;
    };
    // drawn when something moved (a new result, the view turned), at most once per display frame
    view3d.dirty = true;
    controls.addEventListener("change", () => { view3d.dirty = true; });
    const loop = () => {
      if (view3d.dirty) { renderer.render(scene, cam); view3d.dirty = false; }
      requestAnimationFrame(loop);
    };
    requestAnimationFrame(loop);
    view3d.ready = true;
  }

  // -- the stream ----------------------------------------------------------------------------------
  let ws = null;
  function connect() {
    if (needToken) { setTimeout(connect, 500); return; }
    ws = new WebSocket((location.protocol === "https:" ? "wss://" : "ws://") + location.host + "/ws?" + tq());
    ws.onmessage = (ev) => {
      const r = JSON.parse(ev.data);
      counts.messages++;
      const age = Date.now() - 1000 * r.timestamp;  // meaningful where page and server share a clock
      if (age >= 0 && age < 10000) { lat.push(age); if (lat.length > 30) lat.shift(); }
      addSample(r);
      showAngles(r);
      if (view3d.ready) view3d.place(r);
    };
    ws.onclose = () => { $("angles").textContent = "stream disconnected: reconnecting..."; setTimeout(connect, 1000); };
  }

  // -- controls ------------------------------------------------------------------------------------
  $("bgbtn").onclick = async () => {
    const btn = $("bgbtn"), st = $("bgstate");
    btn.disabled = true;
    for (let n = 3; n > 0; n--) {
      st.textContent = `step out of the camera's view: ${n}`;
      await new Promise((ok) => setTimeout(ok, 1000));
    }
    st.textContent = "capturing...";
    try {
      const r = await api("/background?frames=15", {method: "POST"});
      const j = await r.json();
      st.textContent = r.ok ? "background set (" + j.background + ")" : "not set: " + j.error;
    } catch (e) { st.textContent = "not set: " + e.message; }
    btn.disabled = false;
  };
  async function loadSettings() {
    try {
      const s = await (await api("/settings")).json();
      $("smooth").checked = s.smoothing;
      $("cutoff").value = s.smooth_cutoff;
      $("cutoffval").textContent = s.smooth_cutoff.toFixed(1) + " Hz";
      $("track").checked = s.track;
    } catch (e) { /* asked for the token */ }
  }
  async function saveSettings() {
    $("cutoffval").textContent = Number($("cutoff").value).toFixed(1) + " Hz";
    const body = {smoothing: $("smooth").checked, smooth_cutoff: Number($("cutoff").value), track: $("track").checked};
    try {
      const r = await api("/settings", {method: "POST", body: JSON.stringify(body),
        headers: {"Content-Type": "application/json"}});
      $("setstate").textContent = r.ok ? "" : "not changed: " + (await r.json()).error;
    } catch (e) { $("setstate").textContent = "not changed: " + e.message; }
  }
  for (const id of ["smooth", "cutoff", "track"]) $(id).onchange = saveSettings;

  // recording: POST /recording with the formats ticked, POST /recording/stop, then the files' links
  let recording = false;
  function showRecording(s) {
    recording = s.state === "recording";
    $("recbtn").textContent = recording ? "Stop recording" : "Record";
    $("recbtn").className = recording ? "recording" : "";
    for (const box of document.querySelectorAll(".recfmt")) box.disabled = recording;
    $("recstate").textContent = recording ? `\u25cf ${s.frames} frames, ${s.seconds.toFixed(0)} s` :
      s.state === "idle" ? "" : s.message;
    const files = $("recfiles");
    files.textContent = "";
    if (!recording && s.files) {
      for (const f of s.files) {
        const a = document.createElement("a");
        a.href = f.url + (token ? "?" + tq() : "");
        a.download = s.recording + "-" + f.name;
        a.textContent = `${f.name} (${(f.bytes / 1024).toFixed(0)} KB)`;
        files.appendChild(a);
      }
    }
  }
  async function pollRecording() {
    if (!needToken) {
      try {
        const r = await api("/recording");
        if (r.ok) showRecording(await r.json());
        else if (r.status === 404) { $("recrow").hidden = true; return; }  // a server that records nothing
      } catch (e) { /* the token */ }
    }
    setTimeout(pollRecording, 1000);
  }
  $("recbtn").onclick = async () => {
    $("recbtn").disabled = true;
    try {
      const formats = [...document.querySelectorAll(".recfmt")].filter((b) => b.checked).map((b) => b.value);
      const r = recording ? await api("/recording/stop", {method: "POST"})
        : await api("/recording", {method: "POST", body: JSON.stringify({formats}),
          headers: {"Content-Type": "application/json"}});
      const j = await r.json();
      if (r.ok) showRecording(j); else $("recstate").textContent = "not recorded: " + j.error;
    } catch (e) { $("recstate").textContent = "not recorded: " + e.message; }
    $("recbtn").disabled = false;
  };

  function start() {
    loadSettings();
    if (started) return;
    started = true;
    for (let v = 0; v < VIEWS; v++) addView(v);
    makePlots();
    requestAnimationFrame(draw);
    make3d();
    connect();
    pollRecording();
  }
  poll();
  start();
})();
