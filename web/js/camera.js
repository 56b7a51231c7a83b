// An orbit camera around a target point, driven by mouse, wheel and touch (pointer events).
// Matrices are column-major Float32Arrays, as WebGL takes them.

const MIN_PITCH = -1.45; // radians; just short of straight down/up, where yaw degenerates
const MAX_PITCH = 1.45;

/** Orbit/zoom/pan camera. y is up (the simulation's convention). */
export class OrbitCamera {
  constructor() {
    this.target = [0, 0, 0];
    this.yaw = 0.7; // radians about +y
    this.pitch = 0.45; // radians above the horizontal
    this.distance = 5; // metres from the target
    this.fovY = (45 * Math.PI) / 180;
    this.near = 0.01;
    this.far = 1000;
    /** Set when the user moved the camera; framing a new container leaves it alone. */
    this.userMoved = false;
  }

  /** Looks at a box [min, max] from far enough to see all of it. */
  frame(min, max) {
    this.target = [0, 1, 2].map((axis) => (min[axis] + max[axis]) / 2);
    const size = Math.hypot(max[0] - min[0], max[1] - min[1], max[2] - min[2]);
    this.distance = Math.max(size, 1e-3) / (2 * Math.tan(this.fovY / 2)) * 1.15;
    this.near = this.distance / 1000;
    this.far = this.distance * 100;
  }

  eye() {
    const cp = Math.cos(this.pitch);
    return [
      this.target[0] + this.distance * cp * Math.sin(this.yaw),
      this.target[1] + this.distance * Math.sin(this.pitch),
      this.target[2] + this.distance * cp * Math.cos(this.yaw),
    ];
  }

  /** The world-to-camera matrix. */
  view() {
    return lookAt(this.eye(), this.target, [0, 1, 0]);
  }

  /** The camera-to-clip matrix for a viewport of that aspect ratio (width / height). */
  projection(aspect) {
    const f = 1 / Math.tan(this.fovY / 2);
    const { near, far } = this;
    const m = new Float32Array(16);
    m[0] = f / aspect;
    m[5] = f;
    m[10] = (far + near) / (near - far);
    m[11] = -1;
    m[14] = (2 * far * near) / (near - far);
    return m;
  }

  orbit(dxPixels, dyPixels) {
    this.yaw -= dxPixels * 0.008;
    this.pitch = Math.min(MAX_PITCH, Math.max(MIN_PITCH, this.pitch + dyPixels * 0.008));
    this.userMoved = true;
  }

  /** Moves the target in the view plane; pixels are scaled so the point under the pointer
   * follows it (for a viewport `heightPixels` tall). */
  pan(dxPixels, dyPixels, heightPixels) {
    const scale = (2 * this.distance * Math.tan(this.fovY / 2)) / Math.max(heightPixels, 1);
    const v = this.view();
    const right = [v[0], v[4], v[8]];
    const up = [v[1], v[5], v[9]];
    for (let axis = 0; axis < 3; axis += 1) {
      this.target[axis] += (-dxPixels * right[axis] + dyPixels * up[axis]) * scale;
    }
    this.userMoved = true;
  }

  /** Multiplies the distance by `factor` (below 1 comes closer). */
  zoom(factor) {
    this.distance = Math.min(this.far / 2, Math.max(this.near * 10, this.distance * factor));
    this.userMoved = true;
  }

  /**
   * Wires the camera to an element: left drag orbits, right or middle drag (or shift + drag)
   * pans, the wheel zooms; one finger orbits, two fingers pinch to zoom and drag to pan.
   * `changed` is called after every move.
   */
  attach(element, changed = () => {}) {
    const pointers = new Map();
    let pinch = null;
    element.addEventListener('contextmenu', (event) => event.preventDefault());
    element.addEventListener('pointerdown', (event) => {
      element.setPointerCapture(event.pointerId);
      pointers.set(event.pointerId, { x: event.clientX, y: event.clientY, button: event.button, shift: event.shiftKey });
      pinch = null;
    });
    const release = (event) => {
      pointers.delete(event.pointerId);
      pinch = null;
    };
    element.addEventListener('pointerup', release);
    element.addEventListener('pointercancel', release);
    element.addEventListener('pointermove', (event) => {
      const last = pointers.get(event.pointerId);
      if (!last) return;
      const dx = event.clientX - last.x;
      const dy = event.clientY - last.y;
      last.x = event.clientX;
      last.y = event.clientY;
      if (pointers.size === 1) {
        if (last.button === 0 && !last.shift) this.orbit(dx, dy);
        else this.pan(dx, dy, element.clientHeight);
      } else if (pointers.size === 2) {
        const [a, b] = [...pointers.values()];
        const spread = Math.hypot(a.x - b.x, a.y - b.y);
        const centre = [(a.x + b.x) / 2, (a.y + b.y) / 2];
        if (pinch) {
          if (spread > 0 && pinch.spread > 0) this.zoom(pinch.spread / spread);
          this.pan(centre[0] - pinch.centre[0], centre[1] - pinch.centre[1], element.clientHeight);
        }
        pinch = { spread, centre };
      }
      changed();
    });
    element.addEventListener('wheel', (event) => {
      event.preventDefault();
      // Pixel and line deltas alike: one notch of a mouse wheel is about 10 %.
      const lines = event.deltaMode === 1 ? event.deltaY * 33 : event.deltaY;
      this.zoom(Math.exp(lines * 0.001));
      changed();
    }, { passive: false });
  }
}

function lookAt(eye, target, up) {
  const z = normalize(sub(eye, target));
  const x = normalize(cross(up, z));
  const y = cross(z, x);
  const m = new Float32Array(16);
  m[0] = x[0]; m[4] = x[1]; m[8] = x[2]; m[12] = -dot(x, eye);
  m[1] = y[0]; m[5] = y[1]; m[9] = y[2]; m[13] = -dot(y, eye);
  m[2] = z[0]; m[6] = z[1]; m[10] = z[2]; m[14] = -dot(z, eye);
  m[15] = 1;
  return m;
}

function sub(a, b) { return [a[0] - b[0], a[1] - b[1], a[2] - b[2]]; }
function dot(a, b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
function cross(a, b) {
  return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
}
function normalize(a) {
  const length = Math.hypot(a[0], a[1], a[2]) || 1;
  return [a[0] / length, a[1] / length, a[2] / length];
}
