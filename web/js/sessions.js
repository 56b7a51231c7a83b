// The session bar (every session with its state, particles and steps/s; select, delete) and the
// create form (a preset, a material and every PBF parameter, defaults filled in from the preset
// and the material, the server's validation error shown next to its field).

/** The fields a material sets (GET /api/v1/materials): density and viscosity, the rheology and,
 * for a viscoelastic material only, the conformation model's three. */
const MATERIAL_FIELDS = ['rest_density', 'viscosity', 'rheology', 'elastic_modulus', 'relaxation_time', 'yield_stress'];

/** Whether a schema property is a choice among fixed strings (rheology): a dropdown. */
function isChoice(property) {
  return property.type === 'string' && Array.isArray(property.enum);
}

import { materialLabel, rangeText } from './tuning.js';

/** The list of sessions across the top of the page. */
export class SessionBar {
  /**
   * @param {HTMLElement} element the list
   * @param {{select: (id: string) => void, remove: (id: string) => void}} actions
   */
  constructor(element, actions) {
    this.element = element;
    this.actions = actions;
    this.selected = null;
  }

  /** Redraws the list from `GET /api/v1/sessions`. */
  update(sessions) {
    const items = sessions.map((session) => {
      const item = document.createElement('li');
      item.dataset.session = session.id;
      item.classList.toggle('selected', session.id === this.selected);
      const pick = document.createElement('button');
      pick.type = 'button';
      pick.className = 'pick';
      pick.title = `show ${session.id}`;
      const name = document.createElement('strong');
      name.textContent = session.id;
      const detail = document.createElement('span');
      detail.className = `state state-${session.state}`;
      // The backend only where it is not the default, the CPU.
      const backend = session.backend && session.backend !== 'cpu' ? ` · ${session.backend}` : '';
      detail.textContent = `${session.scene}${backend} · ${session.state} · ${session.particles.toLocaleString('en')} particles · ${session.steps_per_s.toFixed(0)} steps/s`;
      pick.append(name, detail);
      pick.addEventListener('click', () => this.actions.select(session.id));
      const remove = document.createElement('button');
      remove.type = 'button';
      remove.className = 'remove';
      remove.textContent = '×';
      remove.title = `delete ${session.id}`;
      remove.setAttribute('aria-label', `delete ${session.id}`);
      remove.addEventListener('click', () => this.actions.remove(session.id));
      item.append(pick, remove);
      return item;
    });
    this.element.replaceChildren(...items);
  }
}

/** The create form, in a <dialog>. */
export class CreateForm {
  /**
   * @param {HTMLDialogElement} dialog holds a <form> with #create-params for the parameters
   * @param {object[]} presets from `GET /api/v1/presets`
   * @param {object} schema the SimParams JSON Schema
   * @param {(body: object) => Promise<object>} create POSTs the body, resolves to the session
   * @param {object[]} materials from `GET /api/v1/materials`
   */
  constructor(dialog, presets, schema, create, materials = []) {
    this.dialog = dialog;
    this.form = dialog.querySelector('form');
    this.presets = presets;
    this.schema = schema;
    this.create = create;
    this.materials = materials;
    /** The values the form was filled with (preset, then material): what is not sent. */
    this.filled = {};
    this.presetSelect = this.form.elements.scene;
    this.presetSelect.replaceChildren(...presets.map((preset) => new Option(preset.name, preset.name)));
    this.description = dialog.querySelector('#create-description');
    this.materialSelect = this.form.elements.material;
    this.materialSelect.replaceChildren(
      new Option("(preset's own)", ''),
      ...materials.map((m) => new Option(materialLabel(m), m.name)),
    );
    this.materialDescription = dialog.querySelector('#create-material-description');
    this.buildParams(dialog.querySelector('#create-params'));
    this.presetSelect.addEventListener('change', () => this.fillPreset());
    this.materialSelect.addEventListener('change', () => this.fillMaterial());
    this.form.addEventListener('submit', (event) => {
      event.preventDefault();
      this.submit();
    });
    this.form.querySelector('[data-action=cancel]').addEventListener('click', () => dialog.close());
    this.fillPreset();
  }

  /** One labelled input per parameter, with its unit and range from the schema as hints; a
   * dropdown for a string with an `enum`, its default chosen. */
  buildParams(container) {
    container.replaceChildren();
    for (const [name, property] of Object.entries(this.schema.properties ?? {})) {
      const row = document.createElement('div');
      row.className = 'field';
      row.dataset.field = name;
      const label = document.createElement('label');
      label.textContent = name;
      label.title = property.description ?? '';
      const inputs = document.createElement('span');
      inputs.className = 'inputs';
      const components = property.type === 'array' ? property.minItems ?? 3 : 1;
      if (isChoice(property)) {
        const select = document.createElement('select');
        select.name = name;
        select.required = true;
        select.append(...property.enum.map((option) => new Option(option, option)));
        if (property.default !== undefined) select.value = property.default;
        inputs.append(select);
      } else {
        for (let i = 0; i < components; i += 1) {
          const input = document.createElement('input');
          input.type = 'number';
          input.step = property.type === 'integer' ? '1' : 'any';
          input.name = components === 1 ? name : `${name}[${i}]`;
          input.required = true;
          input.setAttribute('aria-label', components === 1 ? name : `${name} ${'xyz'[i]}`);
          inputs.append(input);
        }
      }
      if (components > 1) label.htmlFor = '';
      else label.htmlFor = inputs.firstChild.id = `create-${name}`;
      const hint = document.createElement('small');
      hint.className = 'hint';
      // The server's own description: meaning, unit, default and range, in one sentence or two.
      hint.textContent = property.description ?? `allowed ${rangeText(property)}`;
      const message = document.createElement('small');
      message.className = 'message';
      message.setAttribute('role', 'alert');
      row.append(label, inputs, hint, message);
      container.append(row);
    }
  }

  /** Fills the parameters and particle count with the chosen preset's (and the chosen
   * material's density, viscosity and rheology over them, as the server will apply it). */
  fillPreset() {
    const preset = this.presets.find((p) => p.name === this.presetSelect.value);
    if (!preset) return;
    this.description.textContent = preset.description;
    this.form.elements.particles.value = preset.particles;
    this.fill(preset.params);
    this.fillMaterial();
  }

  /** Fills the fields a material sets with the chosen material's, or with the preset's own for
   * "(preset's own)": the form shows what the server will start with. A Newtonian material
   * sets no conformation fields, so those show the preset's, which the server keeps. */
  fillMaterial() {
    const material = this.materials.find((m) => m.name === this.materialSelect.value);
    const preset = this.presets.find((p) => p.name === this.presetSelect.value);
    this.materialDescription.textContent = material?.description ?? "the preset's own density, viscosity and rheology";
    const values = {};
    for (const name of MATERIAL_FIELDS) {
      const value = material?.[name] ?? preset?.params?.[name];
      if (value !== undefined) values[name] = value;
    }
    this.fill(values);
    this.clearMessages();
  }

  /** Puts `params` into their inputs and remembers them as filled in (not the user's). */
  fill(params) {
    for (const [name, value] of Object.entries(params)) {
      if (Array.isArray(value)) {
        value.forEach((component, i) => {
          const input = this.form.elements[`${name}[${i}]`];
          if (input) input.value = component;
        });
      } else if (this.form.elements[name]) {
        this.form.elements[name].value = value;
      }
      this.filled[name] = value;
    }
  }

  open() {
    this.clearMessages();
    this.dialog.showModal();
  }

  clearMessages() {
    for (const message of this.form.querySelectorAll('.message')) message.textContent = '';
    for (const row of this.form.querySelectorAll('.refused')) row.classList.remove('refused');
  }

  /** The body of `POST /api/v1/sessions` from the form: the material by name and only the
   * parameters the user changed from what was filled in, so the server resolves the rest. */
  body() {
    const elements = this.form.elements;
    const params = {};
    if (elements.material.value) params.material = elements.material.value;
    for (const [name, property] of Object.entries(this.schema.properties ?? {})) {
      let value;
      if (property.type === 'array') {
        const components = property.minItems ?? 3;
        value = Array.from({ length: components }, (_, i) => Number(elements[`${name}[${i}]`].value));
      } else if (isChoice(property)) {
        value = elements[name].value; // Sent as the string it is.
      } else {
        value = Number(elements[name].value);
      }
      const filled = this.filled[name];
      const same = Array.isArray(value)
        ? Array.isArray(filled) && value.every((v, i) => v === filled[i])
        : value === filled;
      if (!same) params[name] = value;
    }
    const body = {
      scene: elements.scene.value,
      particles: Number(elements.particles.value),
      pace: elements.pace.value,
      backend: elements.backend.value,
      publish_every: Number(elements.publish_every.value),
      params,
    };
    if (elements.max_steps.value.trim() !== '') body.max_steps = Number(elements.max_steps.value);
    return body;
  }

  async submit() {
    this.clearMessages();
    const submit = this.form.querySelector('[type=submit]');
    submit.disabled = true;
    try {
      await this.create(this.body());
      this.dialog.close();
    } catch (error) {
      this.showError(error);
    } finally {
      submit.disabled = false;
    }
  }

  /** Puts the server's message next to the field it names (`gravity[1]` goes to gravity's
   * row), or at the foot of the form when it names none. */
  showError(error) {
    const field = error.field ?? '';
    const base = field.replace(/\[\d+\]$/, '');
    const target = (base && this.form.querySelector(`[data-field="${CSS.escape(base)}"]`))
      || this.form.querySelector('[data-field=form]');
    target.classList.add('refused');
    target.querySelector('.message').textContent = error.message;
    target.scrollIntoView?.({ block: 'nearest' });
  }
}
