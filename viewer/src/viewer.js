// The viewer: one or several reconstructions (side by side, one shared camera), their cameras as
// frusta textured with the images, a confidence threshold, per-image toggles and the run's numbers.
// Conventions: the scene's cameras are OpenCV-style (x right, y down, z forward); three.js cameras
// look down -z with y up, hence the flips below.
import * as THREE from 'three';
import {OrbitControls} from 'three/addons/controls/OrbitControls.js';
import {ThresholdScale, countAbove, decodeCloud, decodeScene, flattenInfo, formatMetric, formatValue} from 'test3r/data.js';

const SLIDER_STEPS = 1000;
const BACKGROUND = 0x15171c;
const GROUND_TRUTH_COLOR = [255, 64, 200];

const $ = (id) => document.getElementById(id);

function element(tag, attributes = {}, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attributes)) {
    if (k === 'class') e.className = v;
    else if (k.startsWith('on')) e.addEventListener(k.slice(2), v);
    else e.setAttribute(k, v);
  }
  for (const c of children) e.append(c);
  return e;
}

export function showError(message) {
  const box = $('error');
  box.textContent = message;
  box.hidden = false;
  document.body.dataset.error = message;
  delete document.body.dataset.ready;
}

function cameraColor(index, count) {
  return new THREE.Color().setHSL((index / Math.max(1, count)) * 0.85, 0.9, 0.6);
}

// Row-major 4x4 -> Matrix4, and the camera's centre, forward (+z) and up (-y) axes in the world.
function cameraAxes(camera) {
  const m = new THREE.Matrix4().set(...camera.camToWorld);
  const e = m.elements;  // column-major
  return {
    matrix: m,
    centre: new THREE.Vector3(e[12], e[13], e[14]),
    forward: new THREE.Vector3(e[8], e[9], e[10]).normalize(),
    up: new THREE.Vector3(-e[4], -e[5], -e[6]).normalize(),
  };
}

// The median depth of (a sample of) the points in front of a camera: sizes frusta and the view.
function typicalDepth(xyz, axes) {
  const n = xyz.length / 3;
  const stride = Math.max(1, Math.floor(n / 20000));
  const depths = [];
  const p = new THREE.Vector3();
  for (let i = 0; i < n; i += stride) {
    p.set(xyz[3 * i], xyz[3 * i + 1], xyz[3 * i + 2]).sub(axes.centre);
    const d = p.dot(axes.forward);
    if (d > 0 && Number.isFinite(d)) depths.push(d);
  }
  if (depths.length === 0) return 1;
  depths.sort((a, b) => a - b);
  return depths[depths.length >> 1];
}

// What the initial view must show: a sample of the points and every camera's centre (at least a
// box of `size`, e.g. around a lone camera).
function viewSample(xyz, axes, size) {
  const n = xyz.length / 3;
  const stride = Math.max(1, Math.floor(n / 2000));
  const points = [];
  for (let i = 0; i < n; i += stride) points.push(new THREE.Vector3(xyz[3 * i], xyz[3 * i + 1], xyz[3 * i + 2]));
  const cameras = axes.map((a) => a.centre);
  const box = new THREE.Box3().setFromPoints([...points, ...cameras]);
  if (box.isEmpty()) box.setFromCenterAndSize(new THREE.Vector3(), new THREE.Vector3(size, size, size));
  const extent = box.getSize(new THREE.Vector3());
  if (Math.max(extent.x, extent.y, extent.z) < 1e-6 * size) box.expandByScalar(size / 2);
  if (points.length === 0) {  // keep the whole box in view, not just the cameras
    for (let k = 0; k < 8; ++k) {
      cameras.push(new THREE.Vector3(k & 1 ? box.max.x : box.min.x, k & 2 ? box.max.y : box.min.y,
        k & 4 ? box.max.z : box.min.z));
    }
  }
  return {points, cameras, box};
}

// From `direction` towards the middle of the sample: the nearest distance from which every camera
// and 98% of the points are in view.
function placeToFit(camera, sample, direction, up) {
  const target = sample.box.getCenter(new THREE.Vector3());
  const radius = Math.max(1e-9, sample.box.getSize(new THREE.Vector3()).length() / 2);
  const inView = (p) => {
    if (p.clone().applyMatrix4(camera.matrixWorldInverse).z > -1e-3 * radius) return false;  // behind
    const q = p.clone().project(camera);
    return Math.abs(q.x) <= 0.95 && Math.abs(q.y) <= 0.95;
  };
  const fits = (distance) => {
    camera.position.copy(target).addScaledVector(direction, -distance);
    camera.up.copy(up);
    camera.lookAt(target);
    camera.updateMatrixWorld();
    if (!sample.cameras.every(inView)) return false;
    let inside = 0;
    for (const p of sample.points) if (inView(p)) ++inside;
    return inside >= 0.98 * sample.points.length;
  };
  const near = camera.near;
  camera.near = 1e-6 * radius;
  camera.updateProjectionMatrix();
  let lo = 0, hi = 100 * radius;
  for (let i = 0; i < 40; ++i) {
    const mid = (lo + hi) / 2;
    if (fits(mid)) hi = mid;
    else lo = mid;
  }
  camera.near = near;
  camera.updateProjectionMatrix();
  return {position: target.clone().addScaledVector(direction, -hi), target};
}

function cameraSpread(cameras) {
  let spread = 0;
  const centres = cameras.map((c) => cameraAxes(c).centre);
  for (const a of centres) for (const b of centres) spread = Math.max(spread, a.distanceTo(b));
  return spread;
}

// A frustum at depth 1 in the camera's frame (scaled to the scene's size by its parent): lines
// from the centre to the image corners, the image's outline, and the image as a textured quad.
function makeFrustum(camera, color, texture) {
  const corners = [[-0.5, -0.5], [camera.width - 0.5, -0.5], [camera.width - 0.5, camera.height - 0.5],
    [-0.5, camera.height - 0.5]].map(([u, v]) => [(u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy, 1]);
  const lines = [];
  for (let k = 0; k < 4; ++k) {
    lines.push(0, 0, 0, ...corners[k]);
    lines.push(...corners[k], ...corners[(k + 1) % 4]);
  }
  const lineGeometry = new THREE.BufferGeometry();
  lineGeometry.setAttribute('position', new THREE.Float32BufferAttribute(lines, 3));
  const group = new THREE.Group();
  group.add(new THREE.LineSegments(lineGeometry, new THREE.LineBasicMaterial({color})));

  const quad = new THREE.BufferGeometry();
  quad.setAttribute('position', new THREE.Float32BufferAttribute(corners.flat(), 3));
  // Image row 0 (v = -0.5) is the top of the texture (uv.y = 1 with three's default flipY).
  quad.setAttribute('uv', new THREE.Float32BufferAttribute([0, 1, 1, 1, 1, 0, 0, 0], 2));
  quad.setIndex([0, 1, 2, 0, 2, 3]);
  const material = texture ?
    new THREE.MeshBasicMaterial({map: texture, side: THREE.DoubleSide}) :
    new THREE.MeshBasicMaterial({color, side: THREE.DoubleSide, transparent: true, opacity: 0.25});
  const image = new THREE.Mesh(quad, material);
  group.add(image);
  return {group, image};
}

async function loadTexture(jpegBase64) {
  if (!jpegBase64) return null;
  try {
    const texture = await new THREE.TextureLoader().loadAsync('data:image/jpeg;base64,' + jpegBase64);
    texture.colorSpace = THREE.NoColorSpace;  // bytes in, bytes out, like the points' colours
    return texture;
  } catch (e) {
    console.warn('test3r viewer: a thumbnail could not be decoded', e);
    return null;
  }
}

// The TSDF mesh, unlit in its vertex colours (they are the images' pixels), both sides drawn;
// hidden until the mesh toggle is on.
function makeMesh(mesh) {
  const geometry = new THREE.BufferGeometry();
  geometry.setAttribute('position', new THREE.BufferAttribute(mesh.xyz, 3));
  geometry.setAttribute('color', new THREE.BufferAttribute(mesh.rgb, 3, true));
  geometry.setIndex(new THREE.BufferAttribute(mesh.triangles, 1));
  const object = new THREE.Mesh(geometry,
    new THREE.MeshBasicMaterial({vertexColors: true, side: THREE.DoubleSide}));
  object.frustumCulled = false;
  object.visible = false;
  return object;
}

// One reconstruction in its own three.js scene.
class SceneView {
  constructor(data, pointSize) {
    this.data = data;
    this.root = new THREE.Scene();
    this.root.background = new THREE.Color(BACKGROUND);
    this.material = new THREE.PointsMaterial({size: pointSize, vertexColors: true, sizeAttenuation: false});
    this.points = data.ranges.map(({offset, count}) => {
      const geometry = new THREE.BufferGeometry();
      geometry.setAttribute('position',
        new THREE.BufferAttribute(data.xyz.subarray(3 * offset, 3 * (offset + count)), 3));
      geometry.setAttribute('color',
        new THREE.BufferAttribute(data.rgb.subarray(3 * offset, 3 * (offset + count)), 3, true));
      const points = new THREE.Points(geometry, this.material);
      points.frustumCulled = false;
      this.root.add(points);
      return points;
    });
    this.axes = data.cameras.map(cameraAxes);
    const reference = this.axes.length ? this.axes[0] :
      {centre: new THREE.Vector3(), forward: new THREE.Vector3(0, 0, 1), up: new THREE.Vector3(0, -1, 0)};
    this.reference = reference;
    this.depth = typicalDepth(data.xyz, reference);
    if (data.xyz.length === 0 && data.cameras.length > 1) {
      this.depth = Math.max(1e-6, 2 * cameraSpread(data.cameras));
    }
    this.frustumDepth = 0.1 * this.depth;
    this.sample = viewSample(data.xyz, this.axes, this.depth);
    this.rigs = [];
    this.drawn = 0;
    this.mesh = data.mesh ? makeMesh(data.mesh) : null;
    if (this.mesh) this.root.add(this.mesh);
  }

  async addCameras() {
    const n = this.data.cameras.length;
    const textures = await Promise.all(this.data.cameras.map((c) => loadTexture(c.thumbnail)));
    this.data.cameras.forEach((camera, i) => {
      const {group, image} = makeFrustum(camera, cameraColor(i, n), textures[i]);
      group.scale.setScalar(this.frustumDepth);
      const rig = new THREE.Group();
      rig.matrixAutoUpdate = false;
      rig.matrix.copy(this.axes[i].matrix);
      rig.add(group);
      image.userData.cameraIndex = i;
      this.root.add(rig);
      this.rigs.push({rig, image, frustum: group});
    });
  }

  setThreshold(threshold) {
    this.drawn = 0;
    this.above = 0;  // drawn or not: the images' point toggles may hide some
    this.data.ranges.forEach(({offset, count}, i) => {
      const n = countAbove(this.data.conf, offset, count, threshold);
      this.points[i].geometry.setDrawRange(0, n);
      this.above += n;
      if (this.points[i].visible) this.drawn += n;
    });
    return this.drawn;
  }
}

class App {
  constructor(page) {
    this.page = page;
    this.threshold = page.threshold;
    this.views = [];
    this.renderQueued = false;
  }

  async init(timings = {}) {
    const canvasBox = $('view');
    // Fails where the browser has no WebGL 2 (three.js throws "Error creating WebGL context").
    try {
      this.renderer = new THREE.WebGLRenderer({antialias: true});
    } catch (e) {
      throw new Error(`This page needs WebGL 2, which this browser does not provide (${e.message}).`);
    }
    THREE.ColorManagement.enabled = false;
    this.renderer.outputColorSpace = THREE.LinearSRGBColorSpace;
    this.renderer.setPixelRatio(window.devicePixelRatio || 1);
    canvasBox.prepend(this.renderer.domElement);

    let mark = performance.now();
    const lap = (name) => {
      const now = performance.now();
      timings[name] = Math.round(now - mark);
      mark = now;
    };
    const scenes = await Promise.all(this.page.scenes.map(decodeScene));
    lap('decode');
    const pointSize = Number($('point-size').value);
    this.views = scenes.map((s) => new SceneView(s, pointSize));
    await Promise.all(this.views.map((v) => v.addCameras()));
    if (this.page.groundTruth) await this.addGroundTruth(await decodeCloud(this.page.groundTruth), pointSize);
    lap('build');

    // One slider for every scene: its steps are the quantiles of all their confidences.
    const all = new Float32Array(scenes.reduce((n, s) => n + s.conf.length, 0));
    let at = 0;
    for (const s of scenes) {
      all.set(s.conf, at);
      at += s.conf.length;
    }
    this.scale = new ThresholdScale(all, SLIDER_STEPS);
    lap('sort');

    this.camera = new THREE.PerspectiveCamera(50, 1, 0.01, 1000);
    this.field = {vertical: THREE.MathUtils.degToRad(50), horizontal: THREE.MathUtils.degToRad(60)};
    this.buildPanel();
    this.buildLabels();
    this.resize();
    this.resetView();
    new ResizeObserver(() => this.resize()).observe(canvasBox);
    this.setupPicking();
    this.applyThreshold(this.threshold);
    window.test3rViewer = this.testHooks();

    lap('panel');
    this.renderNow();
    // The first frame is on screen after the next animation frame.
    await new Promise((resolve) => requestAnimationFrame(() => requestAnimationFrame(resolve)));
    lap('firstFrame');
    // Milliseconds per stage, for measuring large pages.
    document.body.dataset.timings = JSON.stringify(timings);
    document.body.dataset.ready = '1';
  }

  async addGroundTruth(cloud, pointSize) {
    const geometry = new THREE.BufferGeometry();
    geometry.setAttribute('position', new THREE.BufferAttribute(cloud.xyz, 3));
    let rgb = cloud.rgb;
    if (rgb.length !== cloud.xyz.length) {
      rgb = new Uint8Array(cloud.xyz.length);
      for (let i = 0; i < rgb.length; i += 3) rgb.set(GROUND_TRUTH_COLOR, i);
    }
    geometry.setAttribute('color', new THREE.BufferAttribute(rgb, 3, true));
    this.groundTruthMaterial =
      new THREE.PointsMaterial({size: pointSize, vertexColors: true, sizeAttenuation: false});
    this.groundTruth = this.views.map((v) => {
      const points = new THREE.Points(geometry, this.groundTruthMaterial);
      points.frustumCulled = false;
      points.visible = false;
      v.root.add(points);
      return points;
    });
  }

  // ---- view ----

  viewports() {
    const w = this.width / this.views.length;
    return this.views.map((_, i) => ({
      x: Math.round(i * w), y: 0, width: Math.round((i + 1) * w) - Math.round(i * w), height: this.height,
    }));
  }

  resize() {
    const box = $('view');
    this.width = Math.max(1, box.clientWidth);
    this.height = Math.max(1, box.clientHeight);
    this.renderer.setSize(this.width, this.height);
    this.camera.aspect = this.width / this.views.length / this.height;
    this.fitFov();
    this.renderNow();
  }

  // The widest of the vertical field of view asked for and the one that shows the horizontal field
  // asked for: a camera's whole image stays in view also in the narrow viewports of a comparison.
  fitFov() {
    const {vertical, horizontal} = this.field;
    const fromHorizontal = 2 * Math.atan(Math.tan(horizontal / 2) / this.camera.aspect);
    this.camera.fov = THREE.MathUtils.radToDeg(Math.min(Math.max(vertical, fromHorizontal), 2.8));
    this.camera.updateProjectionMatrix();
  }

  // The field of view of a scene camera, widened by `factor`.
  setField(camera, factor) {
    this.field = camera ?
      {vertical: 2 * Math.atan((factor * camera.height) / 2 / camera.fy),
        horizontal: 2 * Math.atan((factor * camera.width) / 2 / camera.fx)} :
      {vertical: THREE.MathUtils.degToRad(50), horizontal: THREE.MathUtils.degToRad(60)};
    this.fitFov();
  }

  setView(position, target, up) {
    if (this.controls) this.controls.dispose();
    this.camera.position.copy(position);
    this.camera.up.copy(up);
    // OrbitControls orbits about the camera's up axis at construction: a new one per view.
    this.controls = new OrbitControls(this.camera, this.renderer.domElement);
    this.controls.target.copy(target);
    this.controls.addEventListener('change', () => this.requestRender());
    // The camera looked through hides its own frustum until the view moves.
    this.controls.addEventListener('start', () => this.showFrusta());
    this.controls.update();
    const depth = this.views[0].depth;
    this.camera.near = depth * 1e-3;
    this.camera.far = depth * 1e3;
    this.camera.updateProjectionMatrix();
    this.requestRender();
  }

  showFrusta() {
    for (const v of this.views) for (const r of v.rigs) r.frustum.visible = true;
    this.requestRender();
  }

  // From behind and above the first camera, the cloud and the cameras filling the view.
  resetView() {
    this.showFrusta();
    const v = this.views[0];
    const {forward, up} = v.reference;
    this.setField(v.data.cameras[0], 1);
    const direction = forward.clone().addScaledVector(up, -0.35).normalize();
    const {position, target} = placeToFit(this.camera, v.sample, direction, up);
    this.setView(position, target, up);
    $('view-note').textContent = '';
  }

  lookThrough(viewIndex, cameraIndex) {
    const v = this.views[viewIndex];
    const axes = v.axes[cameraIndex];
    const camera = v.data.cameras[cameraIndex];
    this.setField(camera, 1);
    // Just behind the camera's centre so that its own frustum stays out of the way.
    const position = axes.centre.clone().addScaledVector(axes.forward, -1e-3 * v.depth);
    this.setView(position, axes.centre.clone().addScaledVector(axes.forward, v.depth), axes.up);
    this.showFrusta();
    for (const w of this.views) if (w.rigs[cameraIndex]) w.rigs[cameraIndex].frustum.visible = false;
    $('view-note').textContent = `Looking through ${camera.name || 'camera ' + cameraIndex}`;
  }

  requestRender() {
    if (this.renderQueued) return;
    this.renderQueued = true;
    requestAnimationFrame(() => {
      this.renderQueued = false;
      this.renderNow();
    });
  }

  renderNow() {
    if (!this.controls) return;
    const r = this.renderer;
    r.setScissorTest(true);
    this.viewports().forEach((vp, i) => {
      r.setViewport(vp.x, vp.y, vp.width, vp.height);
      r.setScissor(vp.x, vp.y, vp.width, vp.height);
      r.render(this.views[i].root, this.camera);
    });
    r.setScissorTest(false);
  }

  // ---- controls ----

  applyThreshold(threshold) {
    this.threshold = threshold;
    const counts = this.views.map((v) => v.setThreshold(threshold));
    const total = counts.reduce((a, b) => a + b, 0);
    document.body.dataset.points = String(total);
    document.body.dataset.scenePoints = JSON.stringify(counts);
    document.body.dataset.threshold = String(threshold);
    const shown = threshold > -Infinity ? formatValue(threshold) : 'none';
    $('threshold-value').value = threshold > -Infinity ? String(+threshold.toPrecision(6)) : '';
    $('threshold-shown').textContent = shown;
    const embedded = this.views.reduce((n, v) => n + v.data.conf.length, 0);
    const status = $('status');
    const above = this.views.reduce((n, v) => n + v.above, 0);
    if (total === 0) {
      status.textContent = embedded === 0 ? 'This reconstruction has no points.' :
        above > 0 ? `No point drawn: the ${above} points above ${shown} belong to images whose points are hidden.` :
          `No point has confidence above ${shown} (of ${embedded} points): lower the threshold.`;
      status.classList.add('empty');
    } else {
      status.textContent = `${total} points drawn with confidence above ${shown} (of ${embedded}).`;
      status.classList.remove('empty');
    }
    this.views.forEach((v, i) => {
      const label = this.labels[i];
      if (label) label.querySelector('.count').textContent = `${counts[i]} points`;
    });
    this.requestRender();
  }

  setImageVisible(index, what, visible) {
    for (const v of this.views) {
      if (what === 'points' && v.points[index]) v.points[index].visible = visible;
      if (what === 'camera' && v.rigs[index]) v.rigs[index].rig.visible = visible && $('show-cameras').checked;
    }
    this.applyThreshold(this.threshold);
  }

  buildPanel() {
    $('title').textContent = this.page.title;
    document.title = this.page.title;
    const slider = $('threshold');
    slider.max = String(SLIDER_STEPS);
    slider.value = String(this.scale.positionOf(this.threshold));
    slider.addEventListener('input', () => this.applyThreshold(this.scale.thresholdAt(Number(slider.value))));
    $('threshold-value').addEventListener('change', (e) => {
      const t = e.target.value.trim() === '' ? -Infinity : Number(e.target.value);
      if (!Number.isNaN(t)) {
        slider.value = String(this.scale.positionOf(t));
        this.applyThreshold(t);
      }
    });
    $('threshold-export').textContent = formatValue(this.page.threshold);
    $('threshold-reset').addEventListener('click', () => {
      slider.value = String(this.scale.positionOf(this.page.threshold));
      this.applyThreshold(this.page.threshold);
    });
    $('point-size').addEventListener('input', (e) => {
      const size = Number(e.target.value);
      for (const v of this.views) v.material.size = size;
      if (this.groundTruthMaterial) this.groundTruthMaterial.size = size;
      $('point-size-shown').textContent = String(size);
      this.requestRender();
    });
    $('show-cameras').addEventListener('change', () => {
      for (const box of document.querySelectorAll('.image-camera')) {
        this.setImageVisible(Number(box.dataset.index), 'camera', box.checked);
      }
    });
    $('reset-view').addEventListener('click', () => this.resetView());
    if (this.views.some((v) => v.mesh)) {
      $('mesh-row').hidden = false;
      $('show-mesh').addEventListener('change', (e) => {
        for (const v of this.views) if (v.mesh) v.mesh.visible = e.target.checked;
        this.requestRender();
      });
    }
    if (this.groundTruth) {
      $('ground-truth-row').hidden = false;
      $('show-ground-truth').addEventListener('change', (e) => {
        for (const p of this.groundTruth) p.visible = e.target.checked;
        this.requestRender();
      });
    }

    // Images: thumbnail (click: look through it), points and camera toggles.
    const list = $('images');
    const count = Math.max(...this.views.map((v) => v.data.cameras.length), 0);
    for (let i = 0; i < count; ++i) {
      const owner = this.views.findIndex((v) => i < v.data.cameras.length);
      const camera = this.views[owner].data.cameras[i];
      const color = '#' + cameraColor(i, this.views[owner].data.cameras.length).getHexString();
      const thumb = camera.thumbnail ?
        element('img', {class: 'thumb', src: 'data:image/jpeg;base64,' + camera.thumbnail, alt: camera.name,
          title: 'Look through this camera'}) :
        element('div', {class: 'thumb', title: 'Look through this camera'});
      thumb.style.borderColor = color;
      thumb.addEventListener('click', () => this.lookThrough(owner, i));
      const points = element('input', {type: 'checkbox', class: 'image-points', 'data-index': i});
      points.checked = true;
      points.addEventListener('change', () => this.setImageVisible(i, 'points', points.checked));
      const cam = element('input', {type: 'checkbox', class: 'image-camera', 'data-index': i});
      cam.checked = true;
      cam.addEventListener('change', () => this.setImageVisible(i, 'camera', cam.checked));
      const counts = this.views.map((v) => (v.data.ranges[i] ? v.data.ranges[i].count : 0)).join(' / ');
      list.append(element('li', {},
        thumb,
        element('div', {class: 'image-info'},
          element('div', {class: 'image-name'}, camera.name || `image ${i}`),
          element('div', {class: 'image-size'}, `${camera.width}x${camera.height}, ${counts} points`),
          element('label', {}, points, ' points'), ' ',
          element('label', {}, cam, ' camera'))));
    }

    // Metrics (comparison pages) and the run's numbers.
    if (this.page.metrics && this.page.metrics.columns.length) {
      const m = this.page.metrics;
      const table = element('table', {id: 'metrics-table'},
        element('thead', {}, element('tr', {}, ...m.columns.map((c) => element('th', {}, c)))),
        element('tbody', {}, ...m.rows.map((row) =>
          element('tr', {}, ...row.map((c) => element('td', {}, formatMetric(c)))))));
      $('metrics').append(element('h2', {}, 'Metrics'), table);
    }
    const info = $('run-info');
    this.views.forEach((v) => {
      const rows = flattenInfo(v.data.run);
      const embedded = v.data.conf.length;
      rows.push(['points embedded', embedded < v.data.pointsTotal ?
        `${embedded} of ${v.data.pointsTotal} (uniform subsample)` : String(embedded)]);
      info.append(element('h2', {}, this.views.length > 1 ? v.data.name : 'Run'),
        element('table', {class: 'run-table'}, element('tbody', {}, ...rows.map(([k, val]) =>
          element('tr', {}, element('th', {}, k), element('td', {}, val))))));
    });
    $('footer').textContent = `three.js r${THREE.REVISION}. ` +
      'Drag: orbit, right-drag: pan, wheel: zoom, click a frustum: look through it.';
  }

  buildLabels() {
    this.labels = [];
    if (this.views.length < 2) return;
    const box = $('labels');
    this.views.forEach((v) => {
      const label = element('div', {class: 'label'},
        element('div', {class: 'name'}, v.data.name), element('div', {class: 'count'}, ''));
      box.append(label);
      this.labels.push(label);
    });
  }

  // A click (not a drag) on a frustum's image looks through that camera.
  setupPicking() {
    const canvas = this.renderer.domElement;
    let down = null;
    canvas.addEventListener('pointerdown', (e) => { down = [e.clientX, e.clientY]; });
    canvas.addEventListener('pointerup', (e) => {
      if (!down || Math.hypot(e.clientX - down[0], e.clientY - down[1]) > 4) return;
      const rect = canvas.getBoundingClientRect();
      const x = e.clientX - rect.left;
      const y = e.clientY - rect.top;
      const ports = this.viewports();
      const i = ports.findIndex((vp) => x >= vp.x && x < vp.x + vp.width);
      if (i < 0) return;
      const vp = ports[i];
      const ndc = new THREE.Vector2(((x - vp.x) / vp.width) * 2 - 1, -(y / vp.height) * 2 + 1);
      const raycaster = new THREE.Raycaster();
      raycaster.setFromCamera(ndc, this.camera);
      const targets = this.views[i].rigs.filter((r) => r.rig.visible).map((r) => r.image);
      const hit = raycaster.intersectObjects(targets, false)[0];
      if (hit) this.lookThrough(i, hit.object.userData.cameraIndex);
    });
  }

  // For the browser tests: where the cameras are on the page (CSS pixels).
  testHooks() {
    return {
      projectCameras: () => {
        const rect = this.renderer.domElement.getBoundingClientRect();
        const ports = this.viewports();
        const out = [];
        this.views.forEach((v, i) => v.axes.forEach((axes, k) => {
          const project = (p) => {
            const q = p.clone().project(this.camera);
            return {x: rect.left + ports[i].x + ((q.x + 1) / 2) * ports[i].width,
              y: rect.top + ((1 - q.y) / 2) * ports[i].height, inFront: q.z > -1 && q.z < 1};
          };
          out.push({view: i, camera: k, centre: project(axes.centre),
            image: project(axes.centre.clone().addScaledVector(axes.forward, v.frustumDepth))});
        }));
        return out;
      },
      viewports: () => this.viewports(),
      meshes: () => this.views.map((v) => (v.mesh ?
        {triangles: v.mesh.geometry.index.count / 3, visible: v.mesh.visible} : null)),
      lookThrough: (view, camera) => this.lookThrough(view, camera),
    };
  }
}

export async function start() {
  try {
    const started = performance.now();
    const page = JSON.parse($('test3r-data').textContent);
    // Since navigation started: loading the page and its modules, then parsing the data.
    const timings = {load: Math.round(started), parse: Math.round(performance.now() - started)};
    await new App(page).init(timings);
  } catch (e) {
    showError(e && e.message ? e.message : String(e));
  }
}
