// WebGL2 ray caster: intensity, gradient and AO as 3D textures, the TF as a 4096-texel RGBA table.
import fragmentSource from "./shaders/raycast.frag.glsl";
import vertexSource from "./shaders/raycast.vert.glsl";
import { type CameraState, rayFrame, type Vec3 } from "./camera";
import { decodeHalf, gradient } from "./volume";
import type { VolumeData } from "./api";

export interface RenderSettings {
  step: number; // world units
  jitter: boolean;
  shading: boolean;
  ambient: number;
  diffuse: number;
  specular: number;
  shininess: number;
  aoStrength: number;
  aoOnly: boolean;
  earlyStop: number;
  background: Vec3;
  clip: { enabled: boolean; normal: Vec3; offset: number };
}

/** The defaults of dvao.render.RenderSettings (without jitter, as the comparison test needs). */
export function defaultSettings(): RenderSettings {
  return {
    step: 0.5, jitter: false, shading: true, ambient: 0.4, diffuse: 0.6, specular: 0.2,
    shininess: 20, aoStrength: 1, aoOnly: false, earlyStop: 0.99, background: [0, 0, 0],
    clip: { enabled: false, normal: [1, 0, 0], offset: 0 },
  };
}

function compile(gl: WebGL2RenderingContext, type: number, source: string): WebGLShader {
  const s = gl.createShader(type)!;
  gl.shaderSource(s, source);
  gl.compileShader(s);
  if (!gl.getShaderParameter(s, gl.COMPILE_STATUS)) throw new Error(`shader: ${gl.getShaderInfoLog(s)}`);
  return s;
}

export class Renderer {
  readonly gl: WebGL2RenderingContext;
  private program: WebGLProgram;
  private loc = new Map<string, WebGLUniformLocation | null>();
  private tex: Record<"intensity" | "gradient" | "ao" | "lut", WebGLTexture>;
  box: Vec3 = [1, 1, 1];
  frame = 0;
  lastFrameMs = 0;

  constructor(readonly canvas: HTMLCanvasElement) {
    const gl = canvas.getContext("webgl2", { preserveDrawingBuffer: true, antialias: false });
    if (!gl) throw new Error("this browser has no WebGL2");
    this.gl = gl;
    const p = gl.createProgram()!;
    gl.attachShader(p, compile(gl, gl.VERTEX_SHADER, vertexSource));
    gl.attachShader(p, compile(gl, gl.FRAGMENT_SHADER, fragmentSource));
    gl.linkProgram(p);
    if (!gl.getProgramParameter(p, gl.LINK_STATUS)) throw new Error(`program: ${gl.getProgramInfoLog(p)}`);
    this.program = p;
    gl.bindVertexArray(gl.createVertexArray());
    this.tex = {
      intensity: this.texture3D(),
      gradient: this.texture3D(),
      ao: this.texture3D(),
      lut: gl.createTexture()!,
    };
    this.setAO(null);
  }

  private texture3D(): WebGLTexture {
    const gl = this.gl;
    const t = gl.createTexture()!;
    gl.bindTexture(gl.TEXTURE_3D, t);
    gl.texParameteri(gl.TEXTURE_3D, gl.TEXTURE_MIN_FILTER, gl.LINEAR);
    gl.texParameteri(gl.TEXTURE_3D, gl.TEXTURE_MAG_FILTER, gl.LINEAR);
    for (const w of [gl.TEXTURE_WRAP_S, gl.TEXTURE_WRAP_T, gl.TEXTURE_WRAP_R]) {
      gl.texParameteri(gl.TEXTURE_3D, w, gl.CLAMP_TO_EDGE);
    }
    return t;
  }

  /** Upload the intensity (R16F) and its gradient (RGBA16F); `box` is the world box it fills. */
  setIntensity(vol: VolumeData, box: Vec3): void {
    const gl = this.gl;
    const [Z, Y, X] = vol.shape;
    this.box = box;
    gl.pixelStorei(gl.UNPACK_ALIGNMENT, 1);
    gl.bindTexture(gl.TEXTURE_3D, this.tex.intensity);
    gl.texImage3D(gl.TEXTURE_3D, 0, gl.R16F, X, Y, Z, 0, gl.RED, gl.HALF_FLOAT, vol.data);
    const spacing: Vec3 = [box[0] / X, box[1] / Y, box[2] / Z];
    const g = gradient(decodeHalf(vol.data), vol.shape, spacing);
    gl.bindTexture(gl.TEXTURE_3D, this.tex.gradient);
    gl.texImage3D(gl.TEXTURE_3D, 0, gl.RGBA16F, X, Y, Z, 0, gl.RGBA, gl.FLOAT, g);
  }

  /** Upload an AO volume (R16F, any grid over the box); null = AO off (1 everywhere). */
  setAO(vol: VolumeData | null): void {
    const gl = this.gl;
    gl.pixelStorei(gl.UNPACK_ALIGNMENT, 1);
    gl.bindTexture(gl.TEXTURE_3D, this.tex.ao);
    if (vol === null) {
      gl.texImage3D(gl.TEXTURE_3D, 0, gl.R16F, 1, 1, 1, 0, gl.RED, gl.HALF_FLOAT, new Uint16Array([0x3c00]));
    } else {
      const [Z, Y, X] = vol.shape;
      gl.texImage3D(gl.TEXTURE_3D, 0, gl.R16F, X, Y, Z, 0, gl.RED, gl.HALF_FLOAT, vol.data);
    }
  }

  /** Upload the TF table: 4096 RGBA float texels as a 64 x 64 RGBA32F texture (read by texelFetch). */
  setLUT(lut: Float32Array): void {
    const gl = this.gl;
    gl.bindTexture(gl.TEXTURE_2D, this.tex.lut);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MIN_FILTER, gl.NEAREST);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MAG_FILTER, gl.NEAREST);
    gl.texImage2D(gl.TEXTURE_2D, 0, gl.RGBA32F, 64, lut.length / 4 / 64, 0, gl.RGBA, gl.FLOAT, lut);
  }

  private u(name: string): WebGLUniformLocation | null {
    if (!this.loc.has(name)) this.loc.set(name, this.gl.getUniformLocation(this.program, name));
    return this.loc.get(name)!;
  }

  render(cam: CameraState, s: RenderSettings): void {
    const gl = this.gl;
    const t0 = performance.now();
    const w = this.canvas.width;
    const h = this.canvas.height;
    gl.viewport(0, 0, w, h);
    gl.useProgram(this.program);
    const units: [string, number, WebGLTexture][] = [
      ["uIntensity", gl.TEXTURE_3D, this.tex.intensity],
      ["uGradient", gl.TEXTURE_3D, this.tex.gradient],
      ["uAO", gl.TEXTURE_3D, this.tex.ao],
      ["uLut", gl.TEXTURE_2D, this.tex.lut],
    ];
    units.forEach(([name, target, tex], i) => {
      gl.activeTexture(gl.TEXTURE0 + i);
      gl.bindTexture(target, tex);
      gl.uniform1i(this.u(name), i);
    });
    const f = rayFrame(cam, this.box);
    gl.uniform3fv(this.u("uBox"), this.box);
    gl.uniform3fv(this.u("uEye"), f.eye);
    gl.uniform3fv(this.u("uForward"), f.forward);
    gl.uniform3fv(this.u("uRight"), f.right);
    gl.uniform3fv(this.u("uUp"), f.up);
    gl.uniform1f(this.u("uTanHalfFov"), f.tanHalfFov);
    gl.uniform1f(this.u("uOrthoHalf"), f.orthoHalf);
    gl.uniform2f(this.u("uSize"), w, h);
    gl.uniform1f(this.u("uStep"), s.step);
    gl.uniform1f(this.u("uRefStep"), 1.0);
    gl.uniform1f(this.u("uStartOffset"), 0.5);
    gl.uniform1i(this.u("uJitter"), s.jitter ? 1 : 0);
    gl.uniform1ui(this.u("uFrame"), this.frame++ >>> 0);
    gl.uniform1f(this.u("uEarlyStop"), s.earlyStop);
    gl.uniform1i(this.u("uShading"), s.shading ? 1 : 0);
    gl.uniform1f(this.u("uAmbient"), s.ambient);
    gl.uniform1f(this.u("uDiffuse"), s.diffuse);
    gl.uniform1f(this.u("uSpecular"), s.specular);
    gl.uniform1f(this.u("uShininess"), s.shininess);
    gl.uniform1f(this.u("uAOStrength"), s.aoStrength);
    gl.uniform1i(this.u("uAOOnly"), s.aoOnly ? 1 : 0);
    gl.uniform3fv(this.u("uBackground"), s.background);
    gl.uniform1i(this.u("uClip"), s.clip.enabled ? 1 : 0);
    gl.uniform3fv(this.u("uClipNormal"), s.clip.normal);
    gl.uniform1f(this.u("uClipOffset"), s.clip.offset);
    gl.drawArrays(gl.TRIANGLES, 0, 3);
    this.lastFrameMs = performance.now() - t0; // submission only; the GPU time follows below
    this.timeFrame(t0);
  }

  /** Called with each frame's time from submission until the GPU finished it (ms). */
  onFrameTime: ((ms: number) => void) | null = null;

  /** A fence after the frame, polled without blocking (WebGL2 sync objects): when it signals,
   * the frame is done. Resolution: the polling interval (4 ms) plus task latency. */
  private timeFrame(t0: number): void {
    const gl = this.gl;
    const sync = gl.fenceSync(gl.SYNC_GPU_COMMANDS_COMPLETE, 0);
    if (!sync) return;
    gl.flush();
    const poll = () => {
      if (gl.isContextLost()) return;
      if (gl.getSyncParameter(sync, gl.SYNC_STATUS) === gl.SIGNALED) {
        gl.deleteSync(sync);
        this.onFrameTime?.(performance.now() - t0);
      } else {
        setTimeout(poll, 4);
      }
    };
    setTimeout(poll, 0);
  }

  /** The GPU's name (unmasked when the browser tells it), e.g. to recognise software WebGL. */
  get rendererName(): string {
    const gl = this.gl;
    const ext = gl.getExtension("WEBGL_debug_renderer_info");
    return String(gl.getParameter(ext ? ext.UNMASKED_RENDERER_WEBGL : gl.RENDERER));
  }

  /** Finish drawing and return its RGBA8 pixels, row 0 at the top (for tests and timings). */
  readPixels(): Uint8Array {
    const gl = this.gl;
    const w = this.canvas.width;
    const h = this.canvas.height;
    const raw = new Uint8Array(w * h * 4);
    gl.readPixels(0, 0, w, h, gl.RGBA, gl.UNSIGNED_BYTE, raw);
    const out = new Uint8Array(raw.length);
    for (let r = 0; r < h; r++) out.set(raw.subarray((h - 1 - r) * w * 4, (h - r) * w * 4), r * w * 4);
    return out;
  }
}
