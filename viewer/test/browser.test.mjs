// The viewer in real headless Chromium (Debian's chromium, software WebGL through SwiftShader),
// on the pages that test3r_viewer_test_pages wrote into $TEST3R_VIEWER_PAGES with expected.json.
// Run by run_browser_tests.sh (CTest viewer_browser).
import assert from 'node:assert/strict';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import {after, before, test} from 'node:test';
import {pathToFileURL} from 'node:url';
import {chromium} from 'playwright-core';
import {decodePng} from './png.mjs';

const pages = process.env.TEST3R_VIEWER_PAGES;
const executablePath = process.env.TEST3R_CHROMIUM || '/usr/bin/chromium';
const expected = JSON.parse(fs.readFileSync(path.join(pages, 'expected.json'), 'utf8'));
const BACKGROUND = [0x15, 0x17, 0x1c];

// Software WebGL, nothing in the background that could reach the network.
const ARGS = ['--no-sandbox', '--disable-gpu', '--use-angle=swiftshader', '--enable-unsafe-swiftshader',
  '--disable-background-networking', '--disable-component-update', '--disable-sync', '--no-first-run',
  '--disable-default-apps', '--disable-extensions'];

const profiles = [];
async function launch(extraArgs = []) {
  const profile = fs.mkdtempSync(path.join(os.tmpdir(), 'test3r-viewer-chromium-'));
  profiles.push(profile);
  return chromium.launchPersistentContext(profile, {
    executablePath, headless: true, args: [...ARGS, ...extraArgs], viewport: {width: 1280, height: 800},
  });
}

let context;
before(async () => { context = await launch(); });
after(async () => {
  await context?.close();
  for (const p of profiles) fs.rmSync(p, {recursive: true, force: true});
});

// Opens a page, failing on script errors and on any request that leaves file://.
async function open(name, ctx = context) {
  const page = await ctx.newPage();
  const problems = [];
  page.on('pageerror', (e) => problems.push(`page error: ${e.message}`));
  page.on('request', (r) => {
    if (!/^(file|data|blob):/.test(r.url())) problems.push(`request to ${r.url()}`);
  });
  await page.goto(pathToFileURL(path.join(pages, name)).href);
  return {page, problems};
}

async function waitReady(page) {
  await page.waitForFunction(() => document.body.dataset.ready === '1' || document.body.dataset.error,
    null, {timeout: 60000});
  const error = await page.evaluate(() => document.body.dataset.error);
  assert.equal(error, undefined, `the page shows an error: ${error}`);
}

const points = (page) => page.evaluate(() => Number(document.body.dataset.points));

function differs(rgb, reference = BACKGROUND) {
  return Math.abs(rgb[0] - reference[0]) + Math.abs(rgb[1] - reference[1]) + Math.abs(rgb[2] - reference[2]) > 30;
}

// Screenshot pixels (CSS pixels: the viewport's scale is 1) that are not the background.
function paintedAround(png, x, y, radius) {
  let painted = 0;
  for (let dy = -radius; dy <= radius; ++dy) {
    for (let dx = -radius; dx <= radius; ++dx) {
      const px = Math.round(x) + dx, py = Math.round(y) + dy;
      if (px >= 0 && py >= 0 && px < png.width && py < png.height && differs(png.at(px, py))) ++painted;
    }
  }
  return painted;
}

async function canvasBox(page) {
  return page.locator('#view canvas').boundingBox();
}

async function setAll(page, selector, checked) {
  for (const box of await page.locator(selector).all()) await box.setChecked(checked);
}

test('the page loads offline and reports the points above the export threshold', async () => {
  const {page, problems} = await open('sample.html');
  await waitReady(page);
  assert.equal(expected.pointsAbove, expected.maskedPoints, 'the synthetic masks are conf > threshold');
  assert.ok(expected.pointsAbove > 0 && expected.pointsAbove < expected.points);
  assert.equal(await points(page), expected.pointsAbove);
  assert.match(await page.textContent('#status'), new RegExp(`^${expected.pointsAbove} points drawn`));
  assert.equal(await page.evaluate(() => Number(document.body.dataset.threshold)), expected.threshold);
  assert.equal(await page.locator('#images li').count(), expected.cameras);
  assert.match(await page.textContent('#run-info'), /alignment\.loss/);
  assert.deepEqual(problems, []);
  await page.close();
});

test('moving the threshold slider lowers the count', async () => {
  const {page, problems} = await open('sample.html');
  await waitReady(page);
  const slider = page.locator('#threshold');
  await slider.focus();
  const before = await points(page);
  await page.keyboard.press('PageUp');
  const higher = await points(page);
  assert.ok(higher < before, `count ${higher} after raising the threshold, ${before} before`);
  await page.keyboard.press('End');
  assert.equal(await points(page), 0);
  assert.match(await page.textContent('#status'), /No point has confidence above/);
  await page.keyboard.press('Home');
  assert.equal(await points(page), expected.points, 'position 0 draws every point');
  await page.click('#threshold-reset');
  assert.equal(await points(page), expected.pointsAbove);
  // Hiding one image's points removes them from the count.
  await page.locator('.image-points').first().setChecked(false);
  const withoutFirst = await points(page);
  assert.ok(withoutFirst < expected.pointsAbove && withoutFirst > 0);
  assert.deepEqual(problems, []);
  await page.close();
});

test('the screenshot shows the frusta at the projected cameras and a cloud that is not blank', async () => {
  const {page, problems} = await open('sample.html');
  await waitReady(page);
  await page.screenshot({path: path.join(pages, 'sample.png')});
  const box = await canvasBox(page);
  const cameras = await page.evaluate(() => window.test3rViewer.projectCameras());
  assert.equal(cameras.length, expected.cameras);
  for (const c of cameras) {
    for (const p of [c.centre, c.image]) {
      assert.ok(p.inFront && p.x > box.x && p.x < box.x + box.width && p.y > box.y && p.y < box.y + box.height,
        `camera ${c.camera} projects outside the view: ${JSON.stringify(p)}`);
    }
  }

  // Cameras only: the frusta (lines meeting at the centre, the textured image) are there...
  await setAll(page, '.image-points', false);
  await page.evaluate(() => new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r))));
  const frusta = decodePng(await page.screenshot());
  // ... and nothing is drawn there once the cameras are hidden too.
  await page.locator('#show-cameras').setChecked(false);
  await page.evaluate(() => new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r))));
  const empty = decodePng(await page.screenshot());
  for (const c of cameras) {
    assert.ok(paintedAround(frusta, c.centre.x, c.centre.y, 4) >= 3, `no frustum lines at camera ${c.camera}'s centre`);
    assert.ok(paintedAround(frusta, c.image.x, c.image.y, 2) >= 20, `no image in camera ${c.camera}'s frustum`);
    assert.equal(paintedAround(empty, c.centre.x, c.centre.y, 4), 0);
    assert.equal(paintedAround(empty, c.image.x, c.image.y, 2), 0);
  }

  // Points only: a good share of the view is painted, in several colours.
  await setAll(page, '.image-points', true);
  await page.evaluate(() => new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r))));
  const cloud = decodePng(await page.screenshot());
  let painted = 0, total = 0;
  const colours = new Set();
  for (let y = Math.ceil(box.y); y < box.y + box.height; y += 3) {
    for (let x = Math.ceil(box.x); x < box.x + box.width; x += 3) {
      ++total;
      const rgb = cloud.at(x, y);
      if (differs(rgb)) {
        ++painted;
        colours.add(rgb.map((v) => v >> 5).join(','));
      }
    }
  }
  assert.ok(painted > 0.1 * total, `only ${painted} of ${total} sampled pixels show points`);
  assert.ok(colours.size >= 8, `the cloud has only ${colours.size} colours`);
  assert.deepEqual(problems, []);
  await page.close();
});

test('clicking a frustum looks through that camera', async () => {
  const {page, problems} = await open('sample.html');
  await waitReady(page);
  const cameras = await page.evaluate(() => window.test3rViewer.projectCameras());
  await page.mouse.click(cameras[1].image.x, cameras[1].image.y);
  assert.match(await page.textContent('#view-note'), /Looking through view_1\.png/);
  await page.click('#reset-view');
  assert.equal(await page.textContent('#view-note'), '');
  assert.deepEqual(problems, []);
  await page.close();
});

test('a page with no point above the threshold loads and says so', async () => {
  const {page, problems} = await open('zero.html');
  await waitReady(page);
  assert.equal(await points(page), 0);
  assert.match(await page.textContent('#status'), /No point has confidence above 3/);
  assert.deepEqual(problems, []);
  await page.close();
});

test('a reconstruction without points still loads, with its camera', async () => {
  const {page, problems} = await open('empty.html');
  await waitReady(page);
  assert.equal(await points(page), 0);
  assert.match(await page.textContent('#status'), /has no points/);
  const [camera] = await page.evaluate(() => window.test3rViewer.projectCameras());
  assert.ok(camera.centre.inFront && camera.image.inFront);
  assert.deepEqual(problems, []);
  await page.close();
});

test('a page over the cap embeds a uniform subsample and says so', async () => {
  const {page, problems} = await open('subsampled.html');
  await waitReady(page);
  const n = await points(page);
  assert.ok(n > 0 && n < expected.subsampledPoints);
  await page.locator('#threshold').focus();
  await page.keyboard.press('Home');
  assert.equal(await points(page), expected.subsampledPoints);
  assert.match(await page.textContent('#run-info'),
    new RegExp(`${expected.subsampledPoints} of ${expected.points} \\(uniform subsample\\)`));
  assert.deepEqual(problems, []);
  await page.close();
});

test('the comparison page shows every scene, the metrics and the ground-truth toggle', async () => {
  const {page, problems} = await open('comparison.html');
  await waitReady(page);
  assert.deepEqual(await page.evaluate(() => JSON.parse(document.body.dataset.scenePoints)),
    expected.comparisonPointsAbove);
  assert.equal(await page.locator('#labels .label').count(), 3);
  assert.equal(await page.locator('#metrics-table tbody tr').count(), 3);
  const viewports = await page.evaluate(() => window.test3rViewer.viewports());
  assert.equal(viewports.length, 3);
  // One camera for all: each view's cameras project to the same place within its viewport.
  const cameras = await page.evaluate(() => window.test3rViewer.projectCameras());
  const first = cameras.filter((c) => c.view === 0);
  const third = cameras.filter((c) => c.view === 2);
  for (let k = 0; k < first.length; ++k)
    assert.ok(Math.abs(third[k].centre.x - first[k].centre.x - (viewports[2].x - viewports[0].x)) < 1);
  // The ground truth is drawn only when toggled on.
  await setAll(page, '.image-points', false);
  await page.locator('#show-cameras').setChecked(false);
  await page.evaluate(() => new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r))));
  const box = await canvasBox(page);
  const count = (png) => {
    let n = 0;
    for (let y = Math.ceil(box.y); y < box.y + box.height; y += 4)
      for (let x = Math.ceil(box.x); x < box.x + box.width; x += 4) if (differs(png.at(x, y))) ++n;
    return n;
  };
  const hidden = count(decodePng(await page.screenshot()));
  await page.locator('#show-ground-truth').setChecked(true);
  await page.evaluate(() => new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r))));
  const shown = count(decodePng(await page.screenshot()));
  assert.ok(shown > hidden + 100, `ground truth on: ${shown} painted samples, off: ${hidden}`);
  await page.locator('#show-ground-truth').setChecked(false);
  await setAll(page, '.image-points', true);
  await page.locator('#show-cameras').setChecked(true);
  await page.evaluate(() => new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r))));
  await page.screenshot({path: path.join(pages, 'comparison.png')});
  assert.deepEqual(problems, []);
  await page.close();
});

test('a page with a mesh draws it only when the mesh toggle is on', async () => {
  const {page, problems} = await open('mesh.html');
  await waitReady(page);
  assert.equal(await page.locator('#mesh-row').isHidden(), false);
  assert.deepEqual(await page.evaluate(() => window.test3rViewer.meshes()),
    [{triangles: expected.meshTriangles, visible: false}]);
  await setAll(page, '.image-points', false);
  await page.locator('#show-cameras').setChecked(false);
  const box = await canvasBox(page);
  const painted = async () => {
    await page.evaluate(() => new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r))));
    const png = decodePng(await page.screenshot());
    let n = 0;
    for (let y = Math.ceil(box.y); y < box.y + box.height; y += 4)
      for (let x = Math.ceil(box.x); x < box.x + box.width; x += 4) if (differs(png.at(x, y))) ++n;
    return n;
  };
  const hidden = await painted();
  // Every image's points hidden: the status says so rather than blaming the threshold.
  assert.match(await page.locator('#status').textContent(), /belong to images whose points are hidden/);
  await page.locator('#show-mesh').setChecked(true);
  const shown = await painted();
  assert.ok(shown > hidden + 1000, `mesh on: ${shown} painted samples, off: ${hidden}`);
  assert.deepEqual(await page.evaluate(() => window.test3rViewer.meshes()),
    [{triangles: expected.meshTriangles, visible: true}]);
  assert.deepEqual(problems, []);
  await page.close();
});

test('a page without a mesh has no mesh toggle', async () => {
  const {page} = await open('sample.html');
  await waitReady(page);
  assert.equal(await page.locator('#mesh-row').isHidden(), true);
  assert.deepEqual(await page.evaluate(() => window.test3rViewer.meshes()), [null]);
  await page.close();
});

// A page that `test3r reconstruct` wrote (run_browser_tests.sh makes one when given the CLI).
const reconstruction = process.env.TEST3R_RECONSTRUCTION;
test('viewer.html of test3r reconstruct draws scene.ply\'s points at the export threshold',
  {skip: reconstruction ? false : 'no test3r binary given to run_browser_tests.sh'}, async () => {
    const header = fs.readFileSync(path.join(reconstruction, 'scene.ply')).subarray(0, 1024).toString('latin1');
    const plyPoints = Number(/element vertex (\d+)/.exec(header)[1]);
    const page = await context.newPage();
    await page.goto(pathToFileURL(path.join(reconstruction, 'viewer.html')).href);
    await waitReady(page);
    assert.ok(plyPoints > 0);
    assert.equal(await points(page), plyPoints);
    await page.close();
  });

// The demo's comparison page (scripts/readme_screenshot.sh points TEST3R_DEMO_PAGE at a fresh
// `test3r demo`'s index.html); its screenshot is the README's picture.
const demoPage = process.env.TEST3R_DEMO_PAGE;
test('the demo\'s index.html shows its runs and their metric table',
  {skip: demoPage ? false : 'TEST3R_DEMO_PAGE is not set'}, async () => {
    const page = await context.newPage();
    await page.goto(pathToFileURL(demoPage).href);
    await waitReady(page);
    assert.ok(await page.locator('#labels .label').count() >= 3);
    assert.ok(await page.locator('#metrics-table tbody tr').count() >= 3);
    await page.evaluate(() => new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r))));
    await page.screenshot({path: process.env.TEST3R_DEMO_SCREENSHOT || path.join(pages, 'demo.png')});
    await page.close();
  });

test('without WebGL the page shows an error and never becomes ready', async () => {
  const noWebgl = await launch(['--disable-3d-apis']);
  try {
    const {page} = await open('sample.html', noWebgl);
    await page.waitForFunction(() => document.body.dataset.error, null, {timeout: 60000});
    assert.match(await page.textContent('#error'), /needs WebGL/);
    assert.equal(await page.isVisible('#error'), true);
    assert.equal(await page.evaluate(() => document.body.dataset.ready), undefined);
  } finally {
    await noWebgl.close();
  }
});
