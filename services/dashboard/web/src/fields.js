// Form fields with an error line under each: errors from our own checks and from the API
// (whose 4xx bodies name the field) are shown next to the input they concern.

import { h, replace } from './dom.js';

let nextId = 0;

/** A labelled input with its error line; returns {wrap, input, error}. */
export function field(label, input, hint = null) {
  if (!input.id) input.id = `f${++nextId}`;
  const error = h('p', { class: 'field-error', id: `${input.id}-error`, role: 'alert' });
  input.setAttribute('aria-describedby', error.id);
  const wrap = h(
    'div',
    { class: 'field' },
    h('label', { for: input.id }, label),
    input,
    hint ? h('p', { class: 'hint' }, hint) : null,
    error,
  );
  return { wrap, input, error };
}

/** Error lines by key; `form` is the fallback for errors that name no known field. */
export class FieldErrors {
  constructor(formError) {
    this.fields = new Map();
    this.formError = formError;
  }

  add(key, input, error) {
    this.fields.set(key, { input, error });
  }

  remove(key) {
    this.fields.delete(key);
  }

  clear() {
    for (const { input, error } of this.fields.values()) {
      replace(error);
      input?.removeAttribute('aria-invalid');
    }
    replace(this.formError);
  }

  /** Show `message` at `key`, or at the form when no field has that key. */
  set(key, message) {
    const target = this.fields.get(key);
    if (!target) {
      this.formError.append(h('span', { class: 'form-error-line' }, message));
      return;
    }
    if (target.error.textContent) target.error.append(' ');
    target.error.append(message);
    target.input?.setAttribute('aria-invalid', 'true');
  }

  /** Focus the first field showing an error, in registration order. */
  focusFirst() {
    for (const { input, error } of this.fields.values()) {
      if (error.textContent && input) {
        input.focus();
        input.scrollIntoView({ block: 'center' });
        return;
      }
    }
  }

  get any() {
    return [...this.fields.values()].some((f) => f.error.textContent) || !!this.formError.textContent;
  }
}
