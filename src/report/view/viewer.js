// anatomik's 3D view (docs/view.md). Reads the JSON written by report::view, draws every
// model's segments, markers, error lines and joint axes with three.js, and keeps a time slider,
// the residual and knee curves and the `#t=SECONDS` fragment in step.
import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';

const root = document.getElementById('anatomik-view');
const view = JSON.parse(document.getElementById('anatomik-view-data').textContent);
const N = view.time.length;
const Q = view.quantisation;
const MISSING = -32768;

// A binary field: base64 of gzip, inflated by the browser.
async function bytes(s) {
  const bin = atob(s);
  const u = new Uint8Array(bin.length);
  for (let i = 0; i < bin.length; i++) u[i] = bin.charCodeAt(i);
  const stream = new Blob([u]).stream().pipeThrough(new DecompressionStream('gzip'));
  return new Response(stream).arrayBuffer();
}
const i16 = async (s) => new Int16Array(await bytes(s));
const u16 = async (s) => new Uint16Array(await bytes(s));
// Poses and markers are stored as frame-to-frame differences (`stride` codes a frame): sum them
// back; an Int16Array wraps as the Rust side did.
const undelta = (a, stride) => { for (let i = stride; i < a.length; i++) a[i] = a[i] + a[i - stride]; return a; };
const f64 = async (s) => new Float64Array(await bytes(s));
const f32 = async (s) => new Float32Array(await bytes(s));
function el(tag, cls, text) {
  const e = document.createElement(tag);
  if (cls) e.className = cls;
  if (text !== undefined) e.textContent = text;
  return e;
}

// ---- page structure ---------------------------------------------------------------------------
const stage = el('div', 'av-stage');
const canvas = el('canvas');
const legend = el('div', 'av-legend');
stage.append(canvas, legend);
const bar = el('div', 'av-bar');
const play = el('button', null, 'Play');
play.type = 'button';
const slider = el('input');
slider.type = 'range';
slider.min = 0;
slider.max = Math.max(0, N - 1);
slider.step = 1;
slider.value = 0;
slider.setAttribute('aria-label', 'time');
const clock = el('span', 'av-time');
function toggle(label, checked) {
  const l = el('label');
  const c = el('input');
  c.type = 'checkbox';
  c.checked = checked;
  l.append(c, ' ' + label);
  bar.append(l);
  return c;
}
bar.append(play, slider, clock);
const showAxes = toggle('axes', true);
const showMarkers = toggle('markers', true);
const sideBySide = toggle('side by side', false);
const follow = toggle('follow', true);
const plots = el('canvas', 'av-plots');
const info = el('div', 'av-info');
root.append(stage, bar, plots, info);

// ---- three.js scene ---------------------------------------------------------------------------
const renderer = new THREE.WebGLRenderer({ canvas, antialias: true, preserveDrawingBuffer: true });
renderer.setPixelRatio(window.devicePixelRatio || 1);
const scene = new THREE.Scene();
scene.background = new THREE.Color(0xf4f5f7);
const camera = new THREE.PerspectiveCamera(40, 2, 0.01, 500);
const controls = new OrbitControls(camera, canvas);
controls.enableDamping = false;
scene.add(new THREE.HemisphereLight(0xffffff, 0x777777, 2.2));
const sun = new THREE.DirectionalLight(0xffffff, 1.6);
sun.position.set(3, 6, 2);
scene.add(sun);
const grid = new THREE.GridHelper(40, 80, 0x9a9a9a, 0xc4c4c4);
grid.position.y = view.floor_y - Q.origin[1];
scene.add(grid);

const AXIS_COLOURS = { knee: 0xff00ff, ankle: 0x00c0c0, subtalar: 0xff9900, mtp: 0x55aa00 };
const AXIS_LENGTH = { knee: 0.36, ankle: 0.24, subtalar: 0.22, mtp: 0.16 };
const SIDE_GAP = 0.9;
const UP = new THREE.Vector3(0, 1, 0);
const unitCylinder = new THREE.CylinderGeometry(1, 1, 1, 12);
const unitSphere = new THREE.SphereGeometry(1, 14, 10);
const tmpA = new THREE.Vector3();
const tmpB = new THREE.Vector3();
const tmpQ = new THREE.Quaternion();
const tmpM = new THREE.Matrix4();
const tmpS = new THREE.Vector3();
const ZERO = new THREE.Matrix4().makeScale(0, 0, 0);

// A quantised point (scene coordinates = world − origin) into `out`; false when missing.
function point(arr, i, out) {
  if (arr[i] === MISSING || arr[i + 1] === MISSING || arr[i + 2] === MISSING) return false;
  out.set(arr[i] * Q.step_m, arr[i + 1] * Q.step_m, arr[i + 2] * Q.step_m);
  return true;
}
// Places a unit cylinder between a and b with radius r; hides it when either is missing.
function stretch(mesh, a, b, r) {
  tmpS.subVectors(b, a);
  const len = tmpS.length();
  if (!(len > 1e-9)) {
    mesh.visible = false;
    return;
  }
  mesh.visible = true;
  mesh.position.addVectors(a, b).multiplyScalar(0.5);
  mesh.quaternion.setFromUnitVectors(UP, tmpS.divideScalar(len));
  mesh.scale.set(r, len, r);
}
function errorColour(mm, c) {
  // green up to 5 mm, yellow at 10 mm, red from 20 mm
  if (mm <= 5) c.setRGB(0.1, 0.65, 0.1);
  else if (mm <= 10) c.setRGB(0.1 + 0.85 * (mm - 5) / 5, 0.65 + 0.2 * (mm - 5) / 5, 0.1);
  else c.setRGB(0.95, Math.max(0, 0.85 * (1 - (mm - 10) / 10)), 0.1);
  return c;
}

const models = await Promise.all(view.models.map(async (m, k) => {
  const g = new THREE.Group();
  scene.add(g);
  const colour = new THREE.Color(m.colour);
  const boneMat = new THREE.MeshLambertMaterial({ color: colour });
  const jointMat = new THREE.MeshLambertMaterial({ color: colour.clone().multiplyScalar(0.7) });
  const NL = m.links.length;
  const NM = m.labels.length;
  const children = new Array(NL).fill(0);
  m.links.forEach((l) => { if (l.parent !== null) children[l.parent]++; });
  const bones = [];
  m.links.forEach((l, i) => {
    if (l.parent !== null) bones.push({ from: l.parent, to: i, tip: null, mesh: new THREE.Mesh(unitCylinder, boneMat) });
    if (children[i] === 0 && l.tip) bones.push({ from: i, to: -1, tip: new THREE.Vector3(...l.tip), mesh: new THREE.Mesh(unitCylinder, boneMat) });
  });
  bones.forEach((b) => g.add(b.mesh));
  const joints = new THREE.InstancedMesh(unitSphere, jointMat, NL);
  g.add(joints);
  const measured = new THREE.InstancedMesh(unitSphere, new THREE.MeshLambertMaterial({ color: 0x222222 }), Math.max(NM, 1));
  const modelMarkers = new THREE.InstancedMesh(unitSphere, new THREE.MeshLambertMaterial({ color: colour }), Math.max(NM, 1));
  const halo = new THREE.InstancedMesh(unitSphere, new THREE.MeshBasicMaterial({ color: 0xff3300, transparent: true, opacity: 0.35, depthWrite: false }), Math.max(NM, 1));
  const swapHalo = new THREE.InstancedMesh(unitSphere, new THREE.MeshBasicMaterial({ color: 0x7a00cc, transparent: true, opacity: 0.45, depthWrite: false }), Math.max(NM, 1));
  const lineGeom = new THREE.BufferGeometry();
  lineGeom.setAttribute('position', new THREE.BufferAttribute(new Float32Array(NM * 6), 3));
  lineGeom.setAttribute('color', new THREE.BufferAttribute(new Float32Array(NM * 6), 3));
  const lines = new THREE.LineSegments(lineGeom, new THREE.LineBasicMaterial({ vertexColors: true }));
  const markerGroup = new THREE.Group();
  markerGroup.add(measured, modelMarkers, halo, swapHalo, lines);
  g.add(markerGroup);
  const axes = m.axes.map((a) => {
    const mat = new THREE.MeshBasicMaterial({ color: AXIS_COLOURS[a.kind] });
    const rod = new THREE.Mesh(unitCylinder, mat);
    const dot = new THREE.Mesh(unitSphere, mat);
    dot.scale.setScalar(0.012);
    g.add(rod, dot);
    return { ...a, rod, dot };
  });
  const poor = new Set(m.poor);
  return {
    m, k, g, bones, joints, measured, modelMarkers, halo, swapHalo, lines, markerGroup, axes, poor,
    poses: undelta(await i16(m.poses), NL * 7), meas: undelta(await i16(m.measured), NM * 3),
    mark: undelta(await i16(m.markers), NM * 3), err: await u16(m.errors),
    axisData: await f64(m.axis_data), curves: await Promise.all(m.curves.map(async (c) => ({ ...c, v: await f32(c.values) }))),
  };
}));

// ---- legend --------------------------------------------------------------------------------------
for (const md of models) {
  const row = el('div');
  const sw = el('span', 'av-swatch');
  sw.style.background = md.m.colour;
  row.append(sw, md.m.name);
  legend.append(row);
}
{
  const row = el('div');
  for (const [kind, c] of Object.entries(AXIS_COLOURS)) {
    const sw = el('span', 'av-swatch');
    sw.style.background = '#' + c.toString(16).padStart(6, '0');
    row.append(sw, kind + ' axis ');
  }
  legend.append(row);
  const marks = el('div', null, 'black: measured · coloured: model · lines: error (green ≤ 5 mm, red ≥ 20 mm) · red halo: poorly fitted · violet: label swap');
  legend.append(marks);
}

// ---- drawing one frame --------------------------------------------------------------------------
let frame = 0;
const pos = [];
function linkPosition(md, f, l, out) {
  return point(md.poses, (f * md.m.links.length + l) * 7, out);
}
function drawModel(md, f, nModels) {
  const NL = md.m.links.length;
  const NM = md.m.labels.length;
  md.g.position.set(0, 0, sideBySide.checked ? (md.k - (nModels - 1) / 2) * SIDE_GAP : 0);
  for (let l = 0; l < NL; l++) {
    if (!pos[l]) pos[l] = { p: new THREE.Vector3(), ok: false };
    pos[l].ok = linkPosition(md, f, l, pos[l].p);
    tmpM.makeScale(0.022, 0.022, 0.022).setPosition(pos[l].p);
    md.joints.setMatrixAt(l, pos[l].ok ? tmpM : ZERO);
  }
  md.joints.instanceMatrix.needsUpdate = true;
  for (const b of md.bones) {
    const a = pos[b.from];
    if (!a.ok) { b.mesh.visible = false; continue; }
    if (b.to >= 0) {
      if (!pos[b.to].ok) { b.mesh.visible = false; continue; }
      stretch(b.mesh, a.p, pos[b.to].p, 0.016);
    } else {
      const i = (f * NL + b.from) * 7 + 3;
      tmpQ.set(md.poses[i] / 32767, md.poses[i + 1] / 32767, md.poses[i + 2] / 32767, md.poses[i + 3] / 32767).normalize();
      tmpB.copy(b.tip).applyQuaternion(tmpQ).add(a.p);
      stretch(b.mesh, a.p, tmpB, 0.014);
    }
  }
  const t = view.time[f];
  const swapping = new Set();
  for (const s of md.m.swaps) if (t >= s.from && t <= s.until) s.labels.forEach((i) => swapping.add(i));
  const lp = md.lines.geometry.attributes.position;
  const lc = md.lines.geometry.attributes.color;
  const c = new THREE.Color();
  for (let j = 0; j < NM; j++) {
    const i = (f * NM + j) * 3;
    const hasM = point(md.meas, i, tmpA);
    const hasX = point(md.mark, i, tmpB);
    tmpM.makeScale(0.011, 0.011, 0.011).setPosition(tmpA);
    md.measured.setMatrixAt(j, hasM ? tmpM : ZERO);
    md.halo.setMatrixAt(j, hasM && md.poor.has(j) ? tmpM.clone().scale(tmpS.set(3, 3, 3)) : ZERO);
    md.swapHalo.setMatrixAt(j, hasM && swapping.has(j) ? tmpM.clone().scale(tmpS.set(3.6, 3.6, 3.6)) : ZERO);
    tmpM.makeScale(0.009, 0.009, 0.009).setPosition(tmpB);
    md.modelMarkers.setMatrixAt(j, hasX ? tmpM : ZERO);
    const e = md.err[f * NM + j];
    if (hasM && hasX && e !== 65535) {
      lp.setXYZ(2 * j, tmpA.x, tmpA.y, tmpA.z);
      lp.setXYZ(2 * j + 1, tmpB.x, tmpB.y, tmpB.z);
      errorColour(e / 10, c);
    } else {
      lp.setXYZ(2 * j, 0, 0, 0);
      lp.setXYZ(2 * j + 1, 0, 0, 0);
      c.setRGB(0, 0, 0);
    }
    lc.setXYZ(2 * j, c.r, c.g, c.b);
    lc.setXYZ(2 * j + 1, c.r, c.g, c.b);
  }
  for (const im of [md.measured, md.modelMarkers, md.halo, md.swapHalo]) im.instanceMatrix.needsUpdate = true;
  lp.needsUpdate = true;
  lc.needsUpdate = true;
  md.lines.geometry.computeBoundingSphere();
  md.markerGroup.visible = showMarkers.checked;
  const NA = md.axes.length;
  md.axes.forEach((a, k) => {
    const i = (f * NA + k) * 6;
    const d = md.axisData;
    const ok = showAxes.checked && [0, 1, 2, 3, 4, 5].every((o) => Number.isFinite(d[i + o]));
    a.rod.visible = ok;
    a.dot.visible = ok;
    if (!ok) return;
    // the page's axis: point p (world) and unit direction u; drawn about p, in scene coordinates
    const half = AXIS_LENGTH[a.kind] / 2;
    tmpA.set(d[i] - Q.origin[0], d[i + 1] - Q.origin[1], d[i + 2] - Q.origin[2]);
    tmpB.set(d[i + 3], d[i + 4], d[i + 5]);
    const p0 = tmpA.clone().addScaledVector(tmpB, -half);
    const p1 = tmpA.clone().addScaledVector(tmpB, half);
    stretch(a.rod, p0, p1, a.kind === 'knee' ? 0.005 : 0.0035);
    a.dot.position.copy(tmpA);
  });
}

const followed = new THREE.Vector3();
let haveFollowed = false;
function followTarget(f) {
  const md = models[0];
  if (!md || !linkPosition(md, f, 0, tmpA)) return;
  // aim between the root and the floor, so that the whole figure is in view
  tmpA.y = Math.max(grid.position.y + 0.45, (tmpA.y + grid.position.y) / 2 + 0.1);
  if (!haveFollowed) {
    controls.target.copy(tmpA);
    camera.position.copy(tmpA).add(new THREE.Vector3(1.9, 0.45, 2.1));
    haveFollowed = true;
  } else if (follow.checked) {
    tmpB.subVectors(tmpA, followed);
    controls.target.add(tmpB);
    camera.position.add(tmpB);
  }
  followed.copy(tmpA);
  controls.update();
}

function render() {
  const w = stage.clientWidth || 800;
  const h = stage.clientHeight || 560;
  if (canvas.width !== Math.floor(w * renderer.getPixelRatio()) || canvas.height !== Math.floor(h * renderer.getPixelRatio())) {
    renderer.setSize(w, h, false);
    camera.aspect = w / h;
    camera.updateProjectionMatrix();
  }
  renderer.render(scene, camera);
}

// In report.html: a cursor over the residual SVG plot (its time axis from view.residual_plot);
// a click on that plot seeks.
const residualCursor = (() => {
  const p = view.residual_plot;
  if (!p) return null;
  const fig = [...document.querySelectorAll('figure')].find((f) =>
    (f.querySelector('figcaption')?.textContent || '').startsWith('Per-frame RMS marker error'));
  const svg = fig?.querySelector('svg');
  if (!svg) return null;
  fig.style.position = 'relative';
  const line = el('div', 'av-cursor');
  line.style.cssText = 'position:absolute;width:2px;background:#000;opacity:0.55;pointer-events:none';
  fig.append(line);
  const px = (t) => p.left + (p.right - p.left) * (t - p.t0) / (p.t1 - p.t0);
  svg.style.cursor = 'crosshair';
  svg.addEventListener('click', (ev) => {
    const r = svg.getBoundingClientRect();
    const x = (ev.clientX - r.left) * p.width / r.width;
    setFrame(frameAt(p.t0 + (p.t1 - p.t0) * (x - p.left) / (p.right - p.left)));
  });
  return (t) => {
    const fr = fig.getBoundingClientRect();
    const sr = svg.getBoundingClientRect();
    line.style.left = `${sr.left - fr.left + px(t) * sr.width / p.width - 1}px`;
    line.style.top = `${sr.top - fr.top}px`;
    line.style.height = `${sr.height}px`;
  };
})();

function setFrame(f) {
  frame = Math.max(0, Math.min(N - 1, f | 0));
  slider.value = frame;
  clock.textContent = `t = ${view.time[frame].toFixed(3)} s (frame ${frame + 1} of ${N})`;
  for (const md of models) drawModel(md, frame, models.length);
  followTarget(frame);
  describe(frame);
  drawPlots();
  if (residualCursor) residualCursor(view.time[frame]);
  render();
}

// ---- the text under the view --------------------------------------------------------------------
function describe(f) {
  info.replaceChildren();
  const t = view.time[f];
  for (const md of models) {
    const m = md.m;
    const NM = m.labels.length;
    let worst = -1;
    let worstMm = -1;
    for (let j = 0; j < NM; j++) {
      const e = md.err[f * NM + j];
      if (e !== 65535 && e / 10 > worstMm) { worstMm = e / 10; worst = j; }
    }
    const rms = m.rms_mm[f];
    const line = el('div');
    const sw = el('span', 'av-swatch');
    sw.style.background = m.colour;
    line.append(sw, `${m.name}: RMS ${rms === null ? 'unsolved' : rms.toFixed(2) + ' mm'}` +
      (worst >= 0 ? `, worst ${m.labels[worst]} ${worstMm.toFixed(1)} mm` : ''));
    if (m.poor.length) {
      line.append(el('span', 'av-warn', ` · poorly fitted: ${m.poor.map((j) => `${m.labels[j]} (RMS ${m.marker_rms_mm[j].toFixed(1)} mm)`).join(', ')}`));
    }
    for (const s of m.swaps) {
      if (t >= s.from && t <= s.until) {
        line.append(el('span', 'av-warn', ` · label swap ${s.labels.map((j) => m.labels[j]).join(' ↔ ')} (${s.from.toFixed(2)}–${s.until.toFixed(2)} s, +${s.jump_mm.toFixed(0)} mm)`));
      }
    }
    info.append(line);
  }
}

// ---- curves: residual RMS and the knee angles, with the time cursor --------------------------
const t0 = N ? view.time[0] : 0;
const t1 = N > 1 ? view.time[N - 1] : t0 + 1;
const PAD_L = 52;
const PAD_R = 10;
function drawPlots() {
  const dpr = window.devicePixelRatio || 1;
  const w = plots.clientWidth || 800;
  const h = plots.clientHeight || 230;
  if (plots.width !== Math.floor(w * dpr)) { plots.width = Math.floor(w * dpr); plots.height = Math.floor(h * dpr); }
  const ctx = plots.getContext('2d');
  ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
  ctx.clearRect(0, 0, w, h);
  ctx.font = '11px sans-serif';
  const x = (t) => PAD_L + (w - PAD_L - PAD_R) * (t - t0) / (t1 - t0);
  const panels = [
    { title: 'RMS marker error (mm)', series: models.map((md) => ({ c: md.m.colour, v: md.m.rms_mm, dash: [] })) },
    { title: 'knee flexion (deg)', series: models.flatMap((md) => md.curves.filter((c) => c.name.includes('knee')).slice(0, 2).map((c, i) => ({ c: md.m.colour, v: c.v, dash: i ? [4, 3] : [] }))) },
  ];
  const ph = h / panels.length;
  panels.forEach((p, k) => {
    const top = k * ph + 14;
    const bottom = (k + 1) * ph - 14;
    let lo = Infinity;
    let hi = -Infinity;
    for (const s of p.series) for (const v of s.v) if (v !== null && Number.isFinite(v)) { lo = Math.min(lo, v); hi = Math.max(hi, v); }
    if (!(hi > lo)) { lo = Number.isFinite(lo) ? lo - 1 : 0; hi = lo + 2; }
    const y = (v) => bottom - (bottom - top) * (v - lo) / (hi - lo);
    ctx.fillStyle = '#444';
    ctx.fillText(p.title, PAD_L + 4, top - 2);
    ctx.fillText(hi.toFixed(1), 2, top + 8);
    ctx.fillText(lo.toFixed(1), 2, bottom);
    ctx.strokeStyle = '#bbb';
    ctx.setLineDash([]);
    ctx.strokeRect(PAD_L, top, w - PAD_L - PAD_R, bottom - top);
    for (const s of p.series) {
      ctx.strokeStyle = s.c;
      ctx.setLineDash(s.dash);
      ctx.lineWidth = 1.5;
      ctx.beginPath();
      let pen = false;
      for (let f = 0; f < N; f++) {
        const v = s.v[f];
        if (v === null || !Number.isFinite(v)) { pen = false; continue; }
        if (pen) ctx.lineTo(x(view.time[f]), y(v)); else ctx.moveTo(x(view.time[f]), y(v));
        pen = true;
      }
      ctx.stroke();
    }
  });
  ctx.setLineDash([]);
  ctx.strokeStyle = '#000';
  ctx.lineWidth = 1;
  ctx.beginPath();
  ctx.moveTo(x(view.time[frame]), 0);
  ctx.lineTo(x(view.time[frame]), h);
  ctx.stroke();
  ctx.fillStyle = '#444';
  ctx.fillText(`${t0.toFixed(2)} s`, PAD_L, h - 2);
  ctx.fillText(`${t1.toFixed(2)} s`, w - PAD_R - 40, h - 2);
}

// ---- time: slider, playback, fragment ---------------------------------------------------------
function frameAt(t) {
  let lo = 0;
  let hi = N - 1;
  while (hi - lo > 1) {
    const mid = (lo + hi) >> 1;
    if (view.time[mid] <= t) lo = mid; else hi = mid;
  }
  return Math.abs(view.time[hi] - t) < Math.abs(view.time[lo] - t) ? hi : lo;
}
function applyHash() {
  const params = new URLSearchParams(location.hash.slice(1));
  if (params.has('axes')) showAxes.checked = params.get('axes') !== '0';
  if (params.has('markers')) showMarkers.checked = params.get('markers') !== '0';
  if (params.has('layout')) sideBySide.checked = params.get('layout') === 'side';
  const t = parseFloat(params.get('t'));
  setFrame(Number.isFinite(t) && N ? frameAt(t) : frame);
}
slider.addEventListener('input', () => setFrame(parseInt(slider.value, 10)));
slider.addEventListener('change', () => {
  const params = new URLSearchParams(location.hash.slice(1));
  params.set('t', view.time[frame].toFixed(3));
  history.replaceState(null, '', '#' + params.toString());
});
for (const c of [showAxes, showMarkers, sideBySide, follow]) c.addEventListener('change', () => setFrame(frame));
let playing = false;
let last = 0;
let playTime = 0;
function tick(now) {
  if (!playing) return;
  playTime += (now - last) / 1000;
  last = now;
  if (playTime > t1) playTime = t0;
  setFrame(frameAt(playTime));
  requestAnimationFrame(tick);
}
play.addEventListener('click', () => {
  playing = !playing;
  play.textContent = playing ? 'Pause' : 'Play';
  if (playing) {
    playTime = view.time[frame] >= t1 ? t0 : view.time[frame];
    last = performance.now();
    requestAnimationFrame(tick);
  }
});
document.addEventListener('keydown', (e) => {
  if (e.target instanceof HTMLInputElement && e.target.type !== 'range' && e.target.type !== 'checkbox') return;
  if (e.key === ' ') { e.preventDefault(); play.click(); }
  if (e.key === 'ArrowRight') setFrame(frame + 1);
  if (e.key === 'ArrowLeft') setFrame(frame - 1);
});
function seek(ev) {
  const r = plots.getBoundingClientRect();
  const t = t0 + (t1 - t0) * (ev.clientX - r.left - PAD_L) / (r.width - PAD_L - PAD_R);
  setFrame(frameAt(t));
}
plots.addEventListener('pointerdown', (ev) => { seek(ev); plots.setPointerCapture(ev.pointerId); });
plots.addEventListener('pointermove', (ev) => { if (ev.buttons) seek(ev); });
controls.addEventListener('change', render);
window.addEventListener('resize', () => setFrame(frame));
window.addEventListener('hashchange', applyHash);
applyHash();
root.dataset.ready = '1';
