import assert from "node:assert/strict";
import { test } from "node:test";
import { cameraFrame, type CameraState, defaultCamera, dot, eyeDistance, orbit, panBy, pixelRay,
  rayFrame, type Vec3, zoomBy } from "../src/camera";

const close = (a: number, b: number, tol = 1e-12) => assert.ok(Math.abs(a - b) <= tol, `${a} != ${b}`);
const closeVec = (a: Vec3, b: Vec3, tol = 1e-12) => a.forEach((v, i) => close(v, b[i], tol));
const cam = (c: Partial<CameraState>): CameraState => ({ ...defaultCamera(), pan: [0, 0], ...c });

test("azimuth 0, elevation 0 looks along +y with +z up and +x right (dvao.render.camera)", () => {
  const f = rayFrame(cam({ azimuth: 0, elevation: 0, zoom: 1, fov: 30 }), [10, 20, 30]);
  closeVec(f.forward, [0, 1, 0]);
  closeVec(f.right, [1, 0, 0]);
  closeVec(f.up, [0, 0, 1]);
});

test("azimuth 90 looks along -x; elevation 90 looks down -z", () => {
  closeVec(rayFrame(cam({ azimuth: 90, elevation: 0 }), [1, 1, 1]).forward, [-1, 0, 0]);
  closeVec(rayFrame(cam({ azimuth: 0, elevation: 90 }), [1, 1, 1]).forward, [0, 0, -1]);
});

test("the frame is orthonormal for any angles", () => {
  for (const [a, e] of [[13, 27], [200, -80], [359, 89]]) {
    const { w, right, up } = cameraFrame(cam({ azimuth: a, elevation: e }));
    close(dot(w, w), 1, 1e-12);
    close(dot(right, right), 1, 1e-12);
    close(dot(up, up), 1, 1e-12);
    close(dot(w, right), 0, 1e-12);
    close(dot(w, up), 0, 1e-12);
    close(dot(right, up), 0, 1e-12);
  }
});

test("zoom 1 frames the bounding sphere: its tangent rays make half the field of view", () => {
  const box: Vec3 = [30, 40, 120];
  const c = cam({ zoom: 1, fov: 30 });
  const d = eyeDistance(c, box);
  close(Math.asin((0.5 * Math.hypot(...box)) / d), (15 * Math.PI) / 180, 1e-12);
});

test("the centre pixel of an odd image looks at the target; rows count from the top", () => {
  const f = rayFrame(cam({ azimuth: 40, elevation: 10 }), [8, 8, 8]);
  closeVec(pixelRay(f, 5, 5, 2, 2).direction, f.forward, 1e-12);
  const top = pixelRay(f, 5, 5, 0, 2).direction;
  assert.ok(dot(top, f.up) > 0);
  const right = pixelRay(f, 5, 5, 2, 4).direction;
  assert.ok(dot(right, f.right) > 0);
});

test("orthographic rays are parallel and spread over zoom * r", () => {
  const box: Vec3 = [2, 2, 2];
  const f = rayFrame(cam({ projection: "orthographic", zoom: 2, azimuth: 0, elevation: 0 }), box);
  const a = pixelRay(f, 2, 2, 0, 0);
  const b = pixelRay(f, 2, 2, 1, 1);
  closeVec(a.direction, b.direction);
  close(Math.hypot(...([0, 1, 2].map((i) => a.origin[i] - b.origin[i]) as Vec3)), 2 * Math.sqrt(3) * Math.SQRT2, 1e-12); // zoom r |(du, dv)| = 2 sqrt(3) sqrt(2)
});

test("orbit, zoom and pan stay in range; pan moves the target in the image plane", () => {
  let c = cam({ elevation: 80 });
  c = orbit(c, 0, 1000);
  close(c.elevation, 89.9);
  c = orbit(c, 100, 0);
  assert.ok(c.azimuth >= 0 && c.azimuth < 360);
  close(zoomBy(cam({ zoom: 1 }), 100).zoom, 1.1);
  assert.equal(zoomBy(cam({ zoom: 1 }), 1e6).zoom, 20);
  const box: Vec3 = [10, 10, 10];
  const p = panBy(cam({ azimuth: 0, elevation: 0 }), box, 10, 0, 100);
  const f0 = rayFrame(cam({ azimuth: 0, elevation: 0 }), box);
  const f1 = rayFrame(p, box);
  const moved: Vec3 = [0, 1, 2].map((i) => f1.eye[i] - f0.eye[i]) as Vec3;
  close(dot(moved, f0.forward), 0, 1e-9);
  assert.ok(dot(moved, f0.right) < 0); // dragging right moves the scene right: the target left
});
