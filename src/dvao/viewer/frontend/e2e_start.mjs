// The page starts with AO on: in the server's start mode (default auto, the quality benchmark's
// pick) the first TF's AO arrives and is shown without a click, and the menu and the image say
// which AO it is; a failed upload leaves the open volume's note. Usage: node e2e_start.mjs URL [ARTIFACTS_DIR] -> one JSON object on stdout
// (checked by test_viewer_e2e.py).
import { join } from "node:path";
import { chromium } from "playwright-core";

const [url, artifacts] = process.argv.slice(2);
const ARGS = ["--headless", "--no-sandbox", "--enable-unsafe-swiftshader", "--use-angle=swiftshader",
  "--disable-background-networking", "--disable-gpu-sandbox"];
const out = { errors: [], steps: {} };

const browser = await chromium.launch({ executablePath: process.env.DVAO_CHROMIUM || "/usr/bin/chromium", args: ARGS });
try {
  const page = await browser.newPage({ viewport: { width: 1100, height: 800 } });
  page.on("pageerror", (e) => out.errors.push(`pageerror: ${e.message}`));
  // The refused upload is logged by the browser as a 400: expected.
  page.on("console", (m) => { if (m.type() === "error" && !m.text().includes("400")) out.errors.push(`console: ${m.text()}`); });
  await page.goto(`${url}?size=128`);
  await page.evaluate(() => window.dvao.ready);
  out.steps.loaded = await page.evaluate(() => ({ mode: document.getElementById("ao-mode").value }));
  // No click: the AO of the first TF arrives by itself.
  await page.waitForFunction(() => window.dvao.stats.lastAO && window.dvao.state.shown, null,
    { timeout: 180_000, polling: 100 });
  await page.waitForTimeout(1500); // the overlay's age is updated once a second
  out.steps.shown = await page.evaluate(() => ({
    mode: document.getElementById("ao-mode").value,
    help: document.getElementById("ao-mode-help").textContent,
    shown: window.dvao.state.shown,
    last: window.dvao.stats.lastAO,
    uploads: window.dvao.stats.aoUploads,
    age: document.getElementById("ao-age").textContent,
  }));
  // "On screen … after the edit" is the time until a frame with that AO finished.
  await page.waitForFunction(() => window.dvao.stats.lastAO.onScreenMs !== null, null, { timeout: 30_000 });
  out.steps.on_screen = await page.evaluate(() => ({ last: window.dvao.stats.lastAO,
    frameMs: window.dvao.state.frameMs, status: document.getElementById("ao-status").textContent }));
  if (artifacts) await page.screenshot({ path: join(artifacts, "start-ao-on.png") });
  // A failed upload: the error shows, and the volume note is the open volume's again.
  const note = await page.evaluate(() => document.getElementById("volume-info").textContent);
  await page.setInputFiles("#volume-upload", { name: "broken.nii", mimeType: "application/octet-stream",
    buffer: Buffer.from("this is not a volume") });
  await page.waitForFunction(() => !document.getElementById("error").hidden, null, { timeout: 30_000 });
  out.steps.failed_upload = await page.evaluate((before) => ({
    before,
    after: document.getElementById("volume-info").textContent,
    error: document.getElementById("error").textContent,
  }), note);
  // A second error 7 s later stays up past the first one's 8 s, then a click dismisses it.
  await page.waitForTimeout(7000);
  await page.setInputFiles("#volume-upload", { name: "second.nrrd", mimeType: "application/octet-stream",
    buffer: Buffer.from("this is not a volume either") });
  await page.waitForFunction(() => document.getElementById("error").textContent.includes("second.nrrd"),
    null, { timeout: 30_000 });
  await page.waitForTimeout(2500);
  const banner = () => page.evaluate(() => ({ hidden: document.getElementById("error").hidden,
    text: document.getElementById("error").textContent }));
  out.steps.second_error = await banner();
  await page.click("#error");
  out.steps.dismissed = await banner();
} catch (e) {
  out.errors.push(`start: ${e.message}`);
} finally {
  await browser.close();
}
process.stdout.write(JSON.stringify(out) + "\n");
