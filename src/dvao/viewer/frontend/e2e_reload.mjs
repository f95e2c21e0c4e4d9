// A reload never shows an earlier page's AO: the page starts with AO off, shows nothing of the
// jobs before it (also one still running when it reloaded), and names no vanished AO result.
// Usage: node e2e_reload.mjs URL [ARTIFACTS_DIR] -> one JSON object on stdout (checked by
// test_viewer_e2e.py).
import { join } from "node:path";
import { chromium } from "playwright-core";

const [url, artifacts] = process.argv.slice(2);
const ARGS = ["--headless", "--no-sandbox", "--enable-unsafe-swiftshader", "--use-angle=swiftshader",
  "--disable-background-networking", "--disable-gpu-sandbox"];
const out = { errors: [], steps: {} };
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
const TF = { name: "e2e", opacity: [[0, 0], [0.4, 0], [0.6, 0.6], [1, 0.8]], color: [] };

const browser = await chromium.launch({ executablePath: process.env.DVAO_CHROMIUM || "/usr/bin/chromium", args: ARGS });
let page;
try {
  page = await browser.newPage({ viewport: { width: 1100, height: 800 } });
  page.on("pageerror", (e) => out.errors.push(`pageerror: ${e.message}`));
  page.on("console", (m) => { if (m.type() === "error") out.errors.push(`console: ${m.text()}`); });
  await page.goto(`${url}?size=128`);
  await page.evaluate(() => window.dvao.ready);
  // LAO alone (the ground truth that follows it by default is switched off, then the TF set),
  // shown and final: nothing replaces it before the next step.
  await page.selectOption("#ao-mode", "lao");
  await page.uncheck("#ao-refine");
  await page.evaluate((tf) => window.dvao.setTF(tf), TF);
  await page.waitForFunction(() => {
    const s = window.dvao.state;
    return s.submitting === 0 && s.shown && s.shown.job === s.job && s.shown.method === "lao" && s.shown.final;
  }, null, { timeout: 120_000, polling: 50 });
  out.steps.before = { shown: await page.evaluate(() => window.dvao.state.shown) };
  // Then the ground truth, started and left running by the reload.
  const laoJob = out.steps.before.shown.job;
  await page.selectOption("#ao-mode", "mc");
  await page.waitForFunction((j) => window.dvao.state.submitting === 0 && window.dvao.state.job > j, laoJob,
    { timeout: 30_000, polling: 20 });
  out.steps.mc_job = await page.evaluate(() => window.dvao.state.job);
  await page.reload();
  await page.evaluate(() => window.dvao.ready);
  await page.check("#ao-only");
  await sleep(6000); // the earlier page's ground truth finishes in this time
  out.steps.after = await page.evaluate(() => ({
    shown: window.dvao.state.shown,
    uploads: window.dvao.stats.aoUploads,
    mode: document.getElementById("ao-mode").value,
    status: document.getElementById("ao-status").textContent,
    error: document.getElementById("error").hidden ? "" : document.getElementById("error").textContent,
  }));
  if (artifacts) await page.screenshot({ path: join(artifacts, "reload-ao-only.png") });
} catch (e) {
  out.errors.push(`reload: ${e.message}`);
  // What the page showed when it failed: its AO status, error line and last AO events.
  out.diagnosis = await page?.evaluate(() => ({
    mode: document.getElementById("ao-mode").value,
    status: document.getElementById("ao-status").textContent,
    error: document.getElementById("error").hidden ? "" : document.getElementById("error").textContent,
    job: window.dvao.state.job,
    events: window.dvao.stats.events.slice(-12),
  })).catch((d) => `no diagnosis: ${d.message}`);
} finally {
  await browser.close();
}
process.stdout.write(JSON.stringify(out) + "\n");
