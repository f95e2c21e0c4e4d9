// The orbit camera of dvao.render.camera (same angles, frame and eye distance), plus a pan offset.
export type Vec3 = [number, number, number];

export interface CameraState {
  azimuth: number; // degrees around +z; 0 looks along +y
  elevation: number; // degrees above the xy plane, clamped to [-89.9, 89.9] by orbit()
  zoom: number; // distance factor: 1 frames the box's bounding sphere
  fov: number; // vertical field of view, degrees
  projection: "perspective" | "orthographic";
  pan: [number, number]; // target offset along (right, up) in world units; 0 = box centre
}

export function defaultCamera(): CameraState {
  return { azimuth: 30, elevation: 20, zoom: 1.2, fov: 30, projection: "perspective", pan: [0, 0] };
}

const rad = (deg: number) => (deg * Math.PI) / 180;

export function cross(a: Vec3, b: Vec3): Vec3 {
  return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
}

export function dot(a: Vec3, b: Vec3): number {
  return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

/** (w, right, up): eye direction from the target, image right, image up (world x, y, z). */
export function cameraFrame(cam: CameraState): { w: Vec3; right: Vec3; up: Vec3 } {
  const a = rad(cam.azimuth);
  const e = rad(cam.elevation);
  const w: Vec3 = [Math.sin(a) * Math.cos(e), -Math.cos(a) * Math.cos(e), Math.sin(e)];
  const right: Vec3 = [Math.cos(a), Math.sin(a), 0];
  const up = cross(right, [-w[0], -w[1], -w[2]]);
  return { w, right, up };
}

export function boxRadius(box: Vec3): number {
  return 0.5 * Math.hypot(box[0], box[1], box[2]);
}

/** Distance from the target to the eye: zoom * r / sin(fov / 2). */
export function eyeDistance(cam: CameraState, box: Vec3): number {
  return (cam.zoom * boxRadius(box)) / Math.sin(rad(cam.fov) / 2);
}

export interface RayFrame {
  eye: Vec3;
  forward: Vec3;
  right: Vec3;
  up: Vec3;
  tanHalfFov: number;
  orthoHalf: number; // > 0 for orthographic
}

export function rayFrame(cam: CameraState, box: Vec3): RayFrame {
  const { w, right, up } = cameraFrame(cam);
  const d = eyeDistance(cam, box);
  const target: Vec3 = [0, 1, 2].map(
    (i) => 0.5 * box[i] + cam.pan[0] * right[i] + cam.pan[1] * up[i],
  ) as Vec3;
  const eye: Vec3 = [0, 1, 2].map((i) => target[i] + d * w[i]) as Vec3;
  return {
    eye,
    forward: [-w[0], -w[1], -w[2]],
    right,
    up,
    tanHalfFov: Math.tan(rad(cam.fov) / 2),
    orthoHalf: cam.projection === "orthographic" ? cam.zoom * boxRadius(box) : 0,
  };
}

/** Ray of pixel (row, col) of a W x H image, row 0 at the top: the rule of generate_rays. */
export function pixelRay(f: RayFrame, width: number, height: number, row: number, col: number) {
  const u = ((2 * (col + 0.5)) / width - 1) * (width / height);
  const v = 1 - (2 * (row + 0.5)) / height;
  if (f.orthoHalf > 0) {
    const origin = [0, 1, 2].map((i) => f.eye[i] + f.orthoHalf * (u * f.right[i] + v * f.up[i])) as Vec3;
    return { origin, direction: f.forward };
  }
  const d = [0, 1, 2].map((i) => f.forward[i] + f.tanHalfFov * (u * f.right[i] + v * f.up[i])) as Vec3;
  const n = Math.hypot(d[0], d[1], d[2]);
  return { origin: f.eye, direction: d.map((x) => x / n) as Vec3 };
}

/** Orbit by a mouse drag of (dx, dy) pixels; elevation stays inside (-90, 90). */
export function orbit(cam: CameraState, dx: number, dy: number, degPerPixel = 0.4): CameraState {
  const elevation = Math.max(-89.9, Math.min(89.9, cam.elevation + dy * degPerPixel));
  let azimuth = (cam.azimuth - dx * degPerPixel) % 360;
  if (azimuth < 0) azimuth += 360;
  return { ...cam, azimuth, elevation };
}

/** Zoom by a wheel delta: each 100 units multiply the distance by 1.1; kept in [0.05, 20]. */
export function zoomBy(cam: CameraState, wheelDelta: number): CameraState {
  const zoom = Math.max(0.05, Math.min(20, cam.zoom * Math.pow(1.1, wheelDelta / 100)));
  return { ...cam, zoom };
}

/** Pan by a drag of (dx, dy) pixels in an image `height` pixels high: the target follows the mouse. */
export function panBy(cam: CameraState, box: Vec3, dx: number, dy: number, height: number): CameraState {
  // World units per pixel at the target: the view's half height there is D tan(fov/2) (or zoom r).
  const half = cam.projection === "orthographic"
    ? cam.zoom * boxRadius(box)
    : eyeDistance(cam, box) * Math.tan(rad(cam.fov) / 2);
  const perPixel = (2 * half) / height;
  return { ...cam, pan: [cam.pan[0] - dx * perPixel, cam.pan[1] + dy * perPixel] };
}
