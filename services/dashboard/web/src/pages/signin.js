// Sign-in with an API token: checked with GET /users/me, then kept in sessionStorage (gone
// when the tab closes).

import { ApiError, getJson, setToken } from '../api.js';
import { h, replace } from '../dom.js';

function safeNext(raw) {
  // Only paths inside the dashboard, never another origin ("//evil.example").
  return raw && raw.startsWith('/') && !raw.startsWith('//') ? raw : '/sessions';
}

export async function signinPage(ctx) {
  document.title = 'Sign in · markerflow';
  const error = h('p', { class: 'field-error', id: 'token-error', role: 'alert' });
  const input = h('input', {
    id: 'token',
    name: 'token',
    type: 'password',
    autocomplete: 'off',
    spellcheck: 'false',
    placeholder: 'mf_…',
    required: true,
    'aria-describedby': 'token-error',
  });
  const submit = h('button', { type: 'submit', class: 'primary' }, 'Sign in');
  const form = h(
    'form',
    { class: 'card narrow', id: 'signin-form', novalidate: true },
    h('h1', {}, 'Sign in'),
    h(
      'p',
      { class: 'muted' },
      'Paste an API token (POST /api/v1/auth/tokens, or ask an admin). It is kept only in this tab.',
    ),
    ctx.query.get('expired') ? h('p', { class: 'notice' }, 'Your token was refused; sign in again.') : null,
    h('label', { for: 'token' }, 'API token'),
    input,
    error,
    h('div', { class: 'actions' }, submit),
  );
  form.addEventListener('submit', async (event) => {
    event.preventDefault();
    const token = input.value.trim();
    replace(error);
    input.removeAttribute('aria-invalid');
    if (!token) {
      replace(error, 'Enter a token.');
      input.setAttribute('aria-invalid', 'true');
      return;
    }
    submit.disabled = true;
    try {
      const me = await getJson('/users/me', { token });
      setToken(token);
      window.dispatchEvent(new CustomEvent('markerflow:signed-in', { detail: me }));
      ctx.navigate(safeNext(ctx.query.get('next')), { replaceState: true });
    } catch (exc) {
      const message = exc instanceof ApiError && exc.status === 401 ? 'This token is invalid or revoked.' : exc.message;
      replace(error, message);
      input.setAttribute('aria-invalid', 'true');
    } finally {
      submit.disabled = false;
    }
  });
  replace(ctx.main, form);
  input.focus();
}
