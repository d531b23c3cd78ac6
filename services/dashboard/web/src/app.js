// The dashboard's shell: a History-API router, the top bar, and the context each page gets
// (its container, the route's parameters, and timers that stop when the page is left).

import { getJson, getToken, clearToken } from './api.js';
import { h, replace } from './dom.js';
import { batchPage, batchesPage } from './pages/batches.js';
import { sessionPage } from './pages/session.js';
import { sessionsPage } from './pages/sessions.js';
import { signinPage } from './pages/signin.js';
import { trialPage } from './pages/trial.js';
import { uploadPage } from './pages/upload.js';

const ROUTES = [
  { pattern: /^\/signin$/, page: signinPage, isPublic: true },
  { pattern: /^\/sessions$/, page: sessionsPage },
  { pattern: /^\/sessions\/new$/, page: uploadPage },
  { pattern: /^\/sessions\/(\d+)$/, page: sessionPage },
  { pattern: /^\/trials\/(\d+)$/, page: trialPage },
  { pattern: /^\/batches$/, page: batchesPage },
  { pattern: /^\/batches\/(\d+)$/, page: batchPage },
];

const main = document.getElementById('main');
const nav = document.getElementById('nav');
const account = document.getElementById('account');
let cleanups = [];
let me = null;

function leavePage() {
  for (const fn of cleanups.splice(0)) {
    try {
      fn();
    } catch (exc) {
      console.error('page cleanup failed', exc);
    }
  }
}

/** Go to `path` (e.g. "/trials/3?run=5") without reloading. */
export function navigate(path, { replaceState = false } = {}) {
  if (replaceState) history.replaceState(null, '', path);
  else history.pushState(null, '', path);
  render();
}

function pageContext(params) {
  const ctx = {
    main,
    params,
    query: new URLSearchParams(location.search),
    navigate,
    me,
    alive: true,
    onLeave(fn) {
      cleanups.push(fn);
    },
    /** Call `fn` now and again after `delayMs()` ms (re-read each time) until the page is
     * left; slower while the tab is hidden. A failing call is logged and tried again. */
    poll(fn, delayMs) {
      let timer = null;
      const tick = async () => {
        try {
          await fn();
        } catch (exc) {
          console.warn('poll failed', exc);
        }
        if (!ctx.alive) return;
        timer = setTimeout(tick, document.hidden ? Math.max(delayMs(), 15_000) : delayMs());
      };
      ctx.onLeave(() => clearTimeout(timer));
      tick();
    },
  };
  ctx.onLeave(() => {
    ctx.alive = false;
  });
  return ctx;
}

async function loadMe() {
  if (me || !getToken()) return me;
  try {
    me = await getJson('/users/me');
  } catch {
    me = null;
  }
  return me;
}

function renderAccount() {
  nav.hidden = !me;
  for (const link of nav.querySelectorAll('a')) {
    const here = location.pathname === link.getAttribute('href');
    link.classList.toggle('active', here);
  }
  if (!me) {
    replace(account);
    return;
  }
  const signOut = h('button', { class: 'link', type: 'button', onclick: () => signOutNow() }, 'Sign out');
  replace(account, h('span', { class: 'muted', 'data-testid': 'me' }, me.email), ' ', signOut);
}

function signOutNow() {
  clearToken();
  me = null;
  navigate('/signin');
}

async function render() {
  leavePage();
  const path = location.pathname.replace(/\/+$/, '') || '/';
  if (path === '/') {
    navigate(getToken() ? '/sessions' : '/signin', { replaceState: true });
    return;
  }
  const route = ROUTES.find((r) => r.pattern.test(path));
  if (!route?.isPublic && !getToken()) {
    const next = encodeURIComponent(location.pathname + location.search);
    navigate(`/signin?next=${next}`, { replaceState: true });
    return;
  }
  if (!route?.isPublic) await loadMe();
  renderAccount();
  const ctx = pageContext(route ? route.pattern.exec(path).slice(1) : []);
  replace(main);
  if (!route) {
    replace(main, h('section', { class: 'card' }, h('h1', {}, 'Not found'), h('p', {}, `No page at ${path}.`)));
    return;
  }
  try {
    await route.page(ctx);
  } catch (exc) {
    console.error(exc);
    if (!ctx.alive) return;
    replace(
      main,
      h(
        'section',
        { class: 'card error-card', role: 'alert' },
        h('h1', {}, 'Something went wrong'),
        h('p', {}, exc.message),
      ),
    );
  }
}

// Same-origin links navigate inside the app; downloads, API links and new tabs do not.
document.addEventListener('click', (event) => {
  const link = event.target.closest('a[href]');
  if (!link || event.defaultPrevented || event.button !== 0) return;
  if (event.metaKey || event.ctrlKey || event.shiftKey || link.target || link.hasAttribute('download')) return;
  const url = new URL(link.href, location.href);
  if (url.origin !== location.origin || url.pathname.startsWith('/api/') || url.pathname.startsWith('/docs')) return;
  event.preventDefault();
  navigate(url.pathname + url.search);
});

window.addEventListener('popstate', render);
window.addEventListener('markerflow:signed-out', () => {
  me = null;
  if (location.pathname !== '/signin') {
    const next = encodeURIComponent(location.pathname + location.search);
    navigate(`/signin?next=${next}&expired=1`, { replaceState: true });
  }
});
window.addEventListener('markerflow:signed-in', (event) => {
  me = event.detail;
});

render();
