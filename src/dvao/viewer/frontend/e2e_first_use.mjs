// First-use checks of the viewer in headless Chromium: a steady panel while
// a TF point is dragged, the AO modes explained and the active AO with its age on the image, AO
// progress, frame time and the slow-frame note.
// Usage: node e2e_first_use.mjs URL [ARTIFACTS_DIR] -> one JSON object on stdout (checked by
// test_viewer_e2e.py); screenshots go to ARTIFACTS_DIR when given.
// The server runs a 64³ AO grid with the 512-ray ground truth: slow enough (seconds on two CPU
// cores) for progress events to arrive.
import { join } from "node:path";
import { chromium } from "playwright-core";

const [url, artifacts] = process.argv.slice(2);
const ARGS = ["--headless", "--no-sandbox", "--enable-unsafe-swiftshader", "--use-angle=swiftshader",
  "--disable-background-networking", "--disable-gpu-sandbox"];
const AO_TIMEOUT = 120_000;
const out = { errors: [], steps: {} };
const t0 = Date.now();
const log = (m) => process.stderr.write(`[first-use ${((Date.now() - t0) / 1000).toFixed(1)} s] ${m}\n`);
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
const TF = { name: "e2e", opacity: [[0, 0], [0.4, 0], [0.6, 0.6], [1, 0.8]], color: [] };

const browser = await chromium.launch({ executablePath: process.env.DVAO_CHROMIUM || "/usr/bin/chromium", args: ARGS });
try {
  const page = await browser.newPage({ viewport: { width: 1100, height: 800 } });
  page.on("pageerror", (e) => out.errors.push(`pageerror: ${e.message}`));
  page.on("console", (m) => {
    // The one refused request of the drag step is logged by the browser as a 400: expected.
    if (m.type() === "error" && !m.text().includes("400")) out.errors.push(`console: ${m.text()}`);
  });
  await page.goto(`${url}?size=256`);
  await page.evaluate(() => window.dvao.ready);
  // Every text the status area and the image overlay show, in order (observed, not polled).
  await page.evaluate(() => {
    window.__seen = { status: [], age: [] };
    for (const [id, key] of [["ao-status", "status"], ["ao-age", "age"]]) {
      const el = document.getElementById(id);
      new MutationObserver(() => window.__seen[key].push(el.textContent)).observe(el, { childList: true, characterData: true, subtree: true });
    }
  });
  const seen = () => page.evaluate(() => window.__seen);
  const panel = () => page.evaluate(() => ({
    help: document.getElementById("ao-mode-help").textContent,
    refine_disabled: document.getElementById("ao-refine").disabled,
    refine_help: document.getElementById("ao-refine-help").textContent,
    age: document.getElementById("ao-age").textContent,
    frame: document.getElementById("frame-time").textContent,
    first_tf: document.getElementById("tf-first").textContent,
    // Fixed-height texts that do not fit (they would be cut off).
    clipped: [...document.querySelectorAll("aside .help, aside .status")].filter((e) => e.scrollHeight > e.clientHeight + 1).map((e) => e.id),
  }));
  const doneFor = (method, job) => page.waitForFunction(([m, j]) => {
    const d = window.dvao;
    return d.stats.events.some((e) => e.state === "done" && e.method === m && e.job >= j && e.job === d.state.job)
      && d.stats.lastAO && d.stats.lastAO.job === d.state.job && d.stats.lastAO.method === m;
  }, [method, job], { timeout: AO_TIMEOUT, polling: 50 });
  const job = () => page.evaluate(() => window.dvao.state.job);

  out.steps.initial = await panel();
  await page.evaluate((tf) => window.dvao.setTF(tf), TF);

  // Ground truth, twice: the second run knows how long the first took and how far it is.
  await page.selectOption("#ao-mode", "mc");
  out.steps.mc_panel = await panel();
  await doneFor("mc", 0);
  log("ground truth 1");
  const bump = { ...TF, opacity: [[0, 0], [0.4, 0], [0.6, 0.62], [1, 0.8]] };
  await page.evaluate((tf) => window.dvao.setTF(tf), bump);
  await sleep(300);
  await doneFor("mc", await job());
  log("ground truth 2");
  const a1 = (await panel()).age;
  await sleep(2200);
  out.steps.mc = { age_after_done: a1, age_later: (await panel()).age,
    events: await page.evaluate(() => window.dvao.stats.events.filter((e) => e.method === "mc")) };

  // LAO with "replace by ground truth": LAO first, then the ground truth, both named on the image.
  await page.selectOption("#ao-mode", "lao");
  out.steps.lao_panel = await panel();
  const j = await job();
  await doneFor("mc", j);
  log("lao then ground truth");

  // Drag a point for ~2 s while AO status lines change and an error appears mid-drag;
  // the editor must not move, and the point must follow the mouse.
  const editor = await page.$("#tf-editor");
  const rect = () => page.evaluate(() => { const r = document.getElementById("tf-editor").getBoundingClientRect(); return [r.left, r.top]; });
  const pixel = (x, a) => page.evaluate(([x, a]) => window.dvao.editorPixel(x, a), [x, a]);
  const pointNear = (x) => page.evaluate((x) => window.dvao.tf().opacity.reduce((b, p) => Math.abs(p[0] - x) < Math.abs(b[0] - x) ? p : b), x);
  const box0 = await editor.boundingBox();
  const [px0, py0] = await pixel(0.6, 0.62);
  await page.mouse.move(box0.x + px0, box0.y + py0);
  await page.mouse.down();
  const drag = [];
  for (let k = 1; k <= 40; k++) {
    if (k === 12) {
      await page.route("**/api/ao", (r) => r.fulfill({ status: 400, contentType: "application/json",
        body: JSON.stringify({ error: "e2e: this edit was refused on purpose" }) }));
    }
    if (k === 20 && artifacts) await page.screenshot({ path: join(artifacts, "first-use-drag.png") });
    if (k === 24) await page.unroute("**/api/ao");
    const a = 0.62 - 0.01 * k;
    const [px, py] = await pixel(0.6, a);
    await page.mouse.move(box0.x + px, box0.y + py);
    await sleep(50);
    const [left, top] = await rect();
    const p = await pointNear(0.6);
    drag.push({ k, a, left, top, point: p, error: await page.evaluate(() => !document.getElementById("error").hidden),
      status: await page.textContent("#ao-status"),
      clipped: await page.evaluate(() => { const e = document.getElementById("ao-status"); return e.scrollHeight > e.clientHeight + 1; }) });
  }
  // A 1-px sideways move changes the opacity by at most the 1-px rounding.
  const before = await pointNear(0.6);
  const [pxe, pye] = await pixel(0.6, 0.22);
  await page.mouse.move(box0.x + pxe + 1, box0.y + pye);
  const sideways = await pointNear(0.6);
  await page.mouse.up();
  out.steps.drag = { start: [box0.x, box0.y], samples: drag, before, sideways,
    plot_height_px: (await pixel(0, 0))[1] - (await pixel(0, 1))[1] };
  log("drag");
  await doneFor("mc", await job());
  out.steps.after_drag = { seen: await seen(), panel: await panel() };

  // Other modes' help and the refine box's state.
  for (const m of ["auto", "dvao", "none"]) {
    await page.selectOption("#ao-mode", m);
    out.steps[`${m}_panel`] = await panel();
  }

  if (artifacts) await page.screenshot({ path: join(artifacts, "first-use-end.png") });
  // Frame time on the image, and the slow-frame note at a size where software WebGL takes seconds.
  const big = await browser.newPage({ viewport: { width: 1100, height: 800 } });
  big.on("pageerror", (e) => out.errors.push(`pageerror (big): ${e.message}`));
  await big.goto(`${url}?size=768`);
  await big.evaluate(() => window.dvao.ready);
  await big.waitForFunction(() => window.dvao.state.frameMs !== null, null, { timeout: 60_000 });
  out.steps.big = await big.evaluate(() => ({
    frame_ms: window.dvao.state.frameMs,
    frame: document.getElementById("frame-time").textContent,
    note: document.getElementById("slow-note").textContent,
    note_hidden: document.getElementById("slow-note").hidden,
    renderer: window.dvao.renderer.rendererName,
  }));
  out.steps.small = await page.evaluate(() => ({ frame_ms: window.dvao.state.frameMs,
    note_hidden: document.getElementById("slow-note").hidden }));
  await big.close();
  log(`frames ${JSON.stringify(out.steps.big)}`);
} catch (e) {
  out.errors.push(`e2e: ${e.stack || e}`);
} finally {
  await browser.close();
}
process.stdout.write(JSON.stringify(out) + "\n");
