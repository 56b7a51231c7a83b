// Live tuning: a slider and a number field per parameter. A change is sent as a PATCH of that
// one field (debounced); the server's answer is the truth: a refused value shows the server's
// message next to the control and the control goes back to the value in force.
//
// The controls' ranges and descriptions come from the server's own schema (SimParams in
// /api/v1/openapi.json), so they cannot drift from what the server accepts. The slider covers
// the range people tune in; the number field takes anything and lets the server judge it.

/** Wait after the last movement of a control before sending, ms. */
export const DEBOUNCE_MS = 150;

/**
 * The tunable parameters, in display order. `scale` is how the slider maps: 'linear' or 'log'
 * (for parameters spanning decades); `slider` the slider's range (kept inside the schema's
 * bounds); `axis` picks one component of a vector parameter (gravity's y); `off: true` on a
 * log slider makes its leftmost position 0 (the parameter switched off), which a log scale
 * cannot reach otherwise. `choice: true` is a dropdown of the schema's `enum` instead of a
 * slider. `rheology` names the only rheology under which the server reads the parameter: under
 * any other the control is disabled (kept in place, showing the value the server keeps).
 */
export const CONTROLS = [
  { field: 'iterations', label: 'iterations', unit: '', scale: 'linear', slider: [1, 30], step: 1, integer: true },
  { field: 'over_relaxation', label: 'over-relaxation ω', unit: '', scale: 'linear', slider: [0.5, 2], step: 0.05 },
  { field: 'substeps', label: 'sub-steps', unit: 'per step', scale: 'linear', slider: [1, 8], step: 1, integer: true },
  { field: 'relaxation', label: 'relaxation ε', unit: '1/m²', scale: 'log', slider: [0.1, 10000] },
  { field: 's_corr_k', label: 's_corr k', unit: '', scale: 'log', slider: [1e-7, 0.1] },
  { field: 's_corr_n', label: 's_corr n', unit: '', scale: 'linear', slider: [1, 8], step: 1, integer: true },
  { field: 's_corr_delta_q', label: 's_corr Δq', unit: '× h', scale: 'linear', slider: [0.05, 0.95], step: 0.01 },
  { field: 'vorticity', label: 'vorticity ε', unit: '', scale: 'linear', slider: [0, 2], step: 0.005 },
  { field: 'xsph', label: 'XSPH c', unit: '', scale: 'linear', slider: [0, 1], step: 0.001 },
  { field: 'viscosity', label: 'viscosity μ', unit: 'Pa·s', scale: 'log', slider: [0.001, 1000], off: true },
  { field: 'rheology', label: 'rheology', choice: true },
  // The viscoelastic materials sit inside these ranges (G 50 to 4000 Pa, λ 0.2 to 1000 s,
  // yield 0 to 800 Pa); the number fields take the schema's whole range.
  { field: 'elastic_modulus', label: 'elastic modulus G', unit: 'Pa', scale: 'log', slider: [1, 100000], off: true, rheology: 'conformation' },
  { field: 'relaxation_time', label: 'relaxation time λ', unit: 's', scale: 'log', slider: [0.001, 10000], rheology: 'conformation' },
  { field: 'yield_stress', label: 'yield stress', unit: 'Pa', scale: 'log', slider: [1, 100000], off: true, rheology: 'conformation' },
  { field: 'gravity', axis: 1, label: 'gravity y', unit: 'm/s²', scale: 'linear', slider: [-30, 5], step: 0.01 },
];

const LOG_STEPS = 1000;

/** The range the server allows, as text, from a JSON Schema property. */
export function rangeText(property) {
  const schema = property?.items ?? property ?? {};
  const low = schema.exclusiveMinimum !== undefined ? `(${schema.exclusiveMinimum}` : `[${schema.minimum ?? '-∞'}`;
  const high = schema.exclusiveMaximum !== undefined ? `${schema.exclusiveMaximum})` : `${schema.maximum ?? '∞'}]`;
  return `${low}, ${high}`;
}

/** The rheology a material or a parameter set has; a server older than the field has only
 * Newtonian fluids. */
function rheologyOf(object) {
  return object?.rheology ?? 'newtonian';
}

/** The fields a viscoelastic material sets besides density and viscosity. */
const VISCOELASTIC_FIELDS = ['elastic_modulus', 'relaxation_time', 'yield_stress'];

/** A material as a dropdown shows it: its name, density and viscosity; a viscoelastic one
 * says so instead of its solvent viscosity, which alone would mislead (its description, shown
 * beside the dropdown, has the figures). */
export function materialLabel(material) {
  if (rheologyOf(material) !== 'newtonian') return `${material.name} (viscoelastic, ${material.rest_density} kg/m³)`;
  return `${material.name} (${material.rest_density} kg/m³, ${material.viscosity} Pa·s)`;
}

/**
 * The material whose density, viscosity and rheology `params` has (within f32 rounding), or
 * null. A viscoelastic material matches only with its elastic modulus, relaxation time and
 * yield stress too; a Newtonian one only under rheology newtonian (it leaves the conformation
 * fields alone, so those do not count).
 * @param {object[]} materials from `GET /api/v1/materials`
 */
export function materialOf(params, materials) {
  const same = (a, b) => Math.abs(a - b) <= 1e-6 * Math.max(Math.abs(a), Math.abs(b));
  return materials.find((m) => {
    if (!same(m.rest_density, params?.rest_density) || !same(m.viscosity, params?.viscosity)) return false;
    if (rheologyOf(m) !== rheologyOf(params)) return false;
    if (rheologyOf(m) === 'newtonian') return true;
    return VISCOELASTIC_FIELDS.every((field) => same(m[field], params?.[field]));
  }) ?? null;
}

/** `spec.slider` inside the schema's own bounds, so the slider offers nothing the server
 * refuses. */
function sliderRange(spec, property) {
  const schema = property?.items ?? property ?? {};
  let [low, high] = spec.slider;
  if (schema.minimum !== undefined) low = Math.max(low, schema.minimum);
  if (schema.maximum !== undefined) high = Math.min(high, schema.maximum);
  return [low, high];
}

/** The tuning panel of the current session. */
export class TuningPanel {
  /**
   * @param {HTMLElement} element where the controls go
   * @param {object} schema the SimParams JSON Schema (properties with ranges and descriptions)
   * @param {(patch: object) => Promise<object>} send PATCHes the session's params, resolving
   *   to the session snapshot or rejecting with an ApiError
   * @param {object[]} materials from `GET /api/v1/materials` (name, description,
   *   rest_density, viscosity, rheology and a viscoelastic one's elastic_modulus,
   *   relaxation_time, yield_stress): a dropdown that PATCHes `{material: name}`
   */
  constructor(element, schema, send, materials = []) {
    this.element = element;
    this.send = send;
    this.params = null;
    this.materials = materials;
    this.controls = new Map();
    element.replaceChildren();
    this.material = materials.length ? this.buildMaterial() : null;
    for (const spec of CONTROLS) {
      const property = schema?.properties?.[spec.field];
      if (!property) continue; // Not a parameter of this server (an older one).
      const control = spec.choice ? this.buildChoice(spec, property) : this.build(spec, property);
      this.controls.set(this.key(spec), control);
    }
  }

  /** The material dropdown: choosing one sends `{material: name}`; it shows the material the
   * parameters in force match, or "custom". */
  buildMaterial() {
    const row = document.createElement('div');
    row.className = 'control material';
    row.dataset.field = 'material';
    const label = document.createElement('label');
    label.htmlFor = 'tune-material';
    label.textContent = 'material';
    label.title = 'Sets rest_density, viscosity and rheology from a named fluid (GET /api/v1/materials)';
    const select = document.createElement('select');
    select.id = 'tune-material';
    select.name = 'material';
    select.append(new Option('custom', ''));
    for (const material of this.materials) {
      const option = new Option(materialLabel(material), material.name);
      option.title = material.description;
      select.append(option);
    }
    const hint = document.createElement('small');
    hint.className = 'hint';
    const message = document.createElement('small');
    message.className = 'message';
    message.setAttribute('role', 'alert');
    row.append(label, select, hint, message);
    this.element.append(row);
    const control = { row, select, hint, message, sequence: 0 };
    select.addEventListener('change', () => {
      if (select.value) this.commitMaterial(control, select.value);
    });
    return control;
  }

  async commitMaterial(control, name) {
    control.sequence += 1;
    const sequence = control.sequence;
    control.message.textContent = '';
    control.row.classList.remove('refused');
    control.row.classList.add('sending');
    try {
      const snapshot = await this.send({ material: name });
      if (sequence !== control.sequence) return;
      this.setParams(snapshot.params);
    } catch (error) {
      if (sequence !== control.sequence) return;
      control.row.classList.add('refused');
      control.message.textContent = error.message;
      if (this.params) this.showMaterial(this.params);
    } finally {
      if (sequence === control.sequence) control.row.classList.remove('sending');
    }
  }

  showMaterial(params) {
    if (!this.material) return;
    const material = materialOf(params, this.materials);
    this.material.select.value = material?.name ?? '';
    this.material.hint.textContent = material?.description ?? 'density, viscosity and rheology of no named material';
  }

  key(spec) {
    return spec.axis === undefined ? spec.field : `${spec.field}[${spec.axis}]`;
  }

  /** A dropdown of the schema's `enum` (rheology): choosing an option PATCHes it at once, as
   * there is nothing to debounce. */
  buildChoice(spec, property) {
    const { row, label, id } = this.labelledRow(spec, property, 'control choice');
    const select = document.createElement('select');
    select.id = id;
    select.name = this.key(spec);
    for (const option of property.enum ?? []) select.append(new Option(option, option));
    if (property.default !== undefined) select.value = property.default;
    const message = document.createElement('small');
    message.className = 'message';
    message.setAttribute('role', 'alert');
    row.append(label, select, message);
    this.element.append(row);
    const control = { spec, row, select, message, timer: null, sequence: 0, editing: false };
    select.addEventListener('change', () => {
      control.editing = true;
      message.textContent = '';
      row.classList.remove('refused');
      this.commit(control, select.value);
    });
    return control;
  }

  /** A control's row and its label (the schema's description as its tooltip), with the id
   * the label points at, for the row's input to take. */
  labelledRow(spec, property, className) {
    const row = document.createElement('div');
    row.className = className;
    row.dataset.field = this.key(spec);
    const label = document.createElement('label');
    const id = `tune-${this.key(spec).replace(/\W/g, '-')}`;
    label.htmlFor = id;
    label.textContent = spec.label;
    label.title = property.description ?? '';
    return { row, label, id };
  }

  build(spec, property) {
    const { row, label, id } = this.labelledRow(spec, property, 'control');
    const slider = document.createElement('input');
    slider.type = 'range';
    slider.id = id;
    slider.name = this.key(spec);
    const range = sliderRange(spec, property);
    if (spec.scale === 'log') {
      slider.min = '0';
      slider.max = String(LOG_STEPS);
      slider.step = '1';
    } else {
      slider.min = String(range[0]);
      slider.max = String(range[1]);
      slider.step = String(spec.step ?? 'any');
    }
    const number = document.createElement('input');
    number.type = 'number';
    number.step = spec.integer ? '1' : 'any';
    number.setAttribute('aria-label', `${spec.label} value`);
    const unit = document.createElement('span');
    unit.className = 'unit';
    unit.textContent = spec.unit;
    const hint = document.createElement('small');
    hint.className = 'hint';
    hint.textContent = `allowed ${rangeText(property)}${spec.off ? '; 0 (leftmost) is off' : ''}`
      + (spec.rheology ? `; read only with rheology ${spec.rheology}` : '');
    const message = document.createElement('small');
    message.className = 'message';
    message.setAttribute('role', 'alert');
    row.append(label, slider, number, unit, hint, message);
    this.element.append(row);

    const control = { spec, range, row, slider, number, unit, message, timer: null, sequence: 0, editing: false, typing: false };
    slider.addEventListener('input', () => {
      const value = this.fromSlider(control, Number(slider.value));
      number.value = format(value, spec);
      this.showOff(control, value);
      this.schedule(control, value);
    });
    // What is being typed is the user's until it is committed (`change`) or left (`blur`): a
    // `params` message arriving meanwhile (the echo of an earlier change, another client's
    // change) must not replace it, or the change would commit the value in force instead.
    number.addEventListener('input', () => {
      control.typing = true;
    });
    number.addEventListener('blur', () => {
      if (!control.typing) return;
      control.typing = false;
      if (!control.editing && this.params) this.show(control, this.params);
    });
    number.addEventListener('change', () => {
      control.typing = false;
      if (number.value.trim() === '') return;
      const value = Number(number.value);
      this.placeSlider(control, value);
      this.schedule(control, value);
    });
    return control;
  }

  fromSlider(control, position) {
    const { spec, range } = control;
    if (spec.scale !== 'log') return position;
    // With `off`, position 0 is 0 and positions 1..LOG_STEPS span the log range.
    const first = spec.off ? 1 : 0;
    if (position < first) return 0;
    const [low, high] = range.map(Math.log10);
    const value = 10 ** (low + ((high - low) * (position - first)) / (LOG_STEPS - first));
    // Three significant figures: what a person can tell apart on a log slider.
    return Number(value.toPrecision(3));
  }

  placeSlider(control, value) {
    const { spec, range, slider } = control;
    if (spec.scale === 'log') {
      const first = spec.off ? 1 : 0;
      const [low, high] = range.map(Math.log10);
      const position = value > 0 ? first + ((Math.log10(value) - low) / (high - low)) * (LOG_STEPS - first) : 0;
      slider.value = String(Math.min(LOG_STEPS, Math.max(value > 0 ? first : 0, Math.round(position))));
    } else {
      slider.value = String(value);
    }
    this.showOff(control, value);
  }

  /** The unit, with "(off)" beside it when a parameter that 0 switches off is 0. */
  showOff(control, value) {
    const { spec, unit } = control;
    if (spec.off) unit.textContent = value === 0 ? `${spec.unit} (off)` : spec.unit;
  }

  schedule(control, value) {
    control.editing = true;
    control.message.textContent = '';
    control.row.classList.remove('refused');
    clearTimeout(control.timer);
    control.timer = setTimeout(() => this.commit(control, value), DEBOUNCE_MS);
  }

  async commit(control, value) {
    const { spec } = control;
    control.sequence += 1;
    const sequence = control.sequence;
    let patch;
    if (spec.axis === undefined) {
      patch = { [spec.field]: value };
    } else {
      const vector = [...(this.params?.[spec.field] ?? [0, 0, 0])];
      vector[spec.axis] = value;
      patch = { [spec.field]: vector };
    }
    control.row.classList.add('sending');
    try {
      const snapshot = await this.send(patch);
      if (sequence !== control.sequence) return; // A later change is on its way.
      control.editing = false;
      this.setParams(snapshot.params);
    } catch (error) {
      if (sequence !== control.sequence) return;
      control.editing = false;
      control.row.classList.add('refused');
      control.message.textContent = error.message;
      // Back to the value in force.
      if (this.params) this.show(control, this.params);
    } finally {
      if (sequence === control.sequence) control.row.classList.remove('sending');
    }
  }

  /** Shows the parameters in force (from hello, a `params` message or a PATCH answer); a
   * control the user is moving or typing in right now keeps what the user set. */
  setParams(params) {
    this.params = params;
    this.showMaterial(params);
    for (const control of this.controls.values()) {
      if (!control.editing && !control.typing) this.show(control, params);
      this.showActive(control, params);
    }
  }

  /** Disables a control the server does not read under the rheology in force (the
   * conformation model's under newtonian); its value stays visible, as the server keeps it. */
  showActive(control, params) {
    const wanted = control.spec.rheology;
    if (!wanted) return;
    const inactive = rheologyOf(params) !== wanted;
    control.row.classList.toggle('inactive', inactive);
    control.slider.disabled = inactive;
    control.number.disabled = inactive;
  }

  show(control, params) {
    const { spec } = control;
    let value = params[spec.field];
    if (spec.axis !== undefined) value = value?.[spec.axis];
    if (value === undefined) return;
    if (spec.choice) {
      control.select.value = value;
      return;
    }
    control.number.value = format(value, spec);
    this.placeSlider(control, value);
  }
}

function format(value, spec) {
  if (spec.integer) return String(Math.round(value));
  if (value !== 0 && (Math.abs(value) < 1e-3 || Math.abs(value) >= 1e5)) return value.toExponential(2);
  return String(Number(value.toPrecision(4)));
}
