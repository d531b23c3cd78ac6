// The public REST API, seen from the browser: bearer token from sessionStorage, JSON in and
// out, and one error type that names the field the API blamed.

export const API = '/api/v1';
const TOKEN_KEY = 'markerflow.token';
const MAX_PAGE = 500; // the API's largest `limit`

export function getToken() {
  return sessionStorage.getItem(TOKEN_KEY);
}

export function setToken(token) {
  sessionStorage.setItem(TOKEN_KEY, token);
}

export function clearToken() {
  sessionStorage.removeItem(TOKEN_KEY);
}

/** An API refusal: `field` is what the API named (e.g. "height_m", "file"), or null. */
export class ApiError extends Error {
  constructor(status, field, message) {
    super(message);
    this.name = 'ApiError';
    this.status = status;
    this.field = field;
  }
}

/** The field a FastAPI validation `loc` points at: ["body", "filter", "enhancer"] -> "filter.enhancer". */
function locField(loc) {
  const parts = (loc ?? []).filter((p, i) => !(i === 0 && ['body', 'query', 'path'].includes(p)));
  return parts.length ? parts.join('.') : null;
}

/** Our 4xx bodies are {"detail": {"field", "message"}}; request validation keeps FastAPI's
 * {"detail": [{"loc", "msg"}, ...]}. Anything else (a proxy's HTML page) becomes a message. */
export async function errorFrom(response) {
  let body = null;
  try {
    body = await response.json();
  } catch {
    // not JSON
  }
  const detail = body?.detail;
  if (detail && typeof detail === 'object' && !Array.isArray(detail) && 'message' in detail) {
    return new ApiError(response.status, detail.field ?? null, detail.message);
  }
  if (Array.isArray(detail) && detail.length) {
    const first = detail[0];
    return new ApiError(response.status, locField(first.loc), first.msg ?? 'invalid request');
  }
  return new ApiError(response.status, null, `${response.status} ${response.statusText}`.trim());
}

function signedOut() {
  clearToken();
  window.dispatchEvent(new CustomEvent('markerflow:signed-out'));
}

/** fetch() against the API with the token; resolves to the Response when it is ok, rejects
 * with ApiError otherwise (401 also signs out, unless `token` was given explicitly). */
export async function request(path, { method = 'GET', json, body, token, headers = {} } = {}) {
  const auth = token ?? getToken();
  const init = { method, headers: { Accept: 'application/json', ...headers } };
  if (auth) init.headers.Authorization = `Bearer ${auth}`;
  if (json !== undefined) {
    init.headers['Content-Type'] = 'application/json';
    init.body = JSON.stringify(json);
  } else if (body !== undefined) {
    init.body = body;
  }
  let response;
  try {
    response = await fetch(`${API}${path}`, init);
  } catch (exc) {
    throw new ApiError(0, null, `cannot reach the API (${exc.message})`);
  }
  if (!response.ok) {
    const error = await errorFrom(response);
    if (response.status === 401 && token === undefined) signedOut();
    throw error;
  }
  return response;
}

export async function getJson(path, options) {
  return (await request(path, options)).json();
}

export async function sendJson(method, path, json) {
  const response = await request(path, { method, json });
  return response.status === 204 ? null : response.json();
}

export async function getText(path) {
  return (await request(path, { headers: { Accept: '*/*' } })).text();
}

/** Every item of a paged list (`{data, count}`), up to `max` items. */
export async function getAll(path, max = 5000) {
  const items = [];
  const sep = path.includes('?') ? '&' : '?';
  for (;;) {
    const page = await getJson(`${path}${sep}skip=${items.length}&limit=${MAX_PAGE}`);
    items.push(...page.data);
    if (!page.data.length || items.length >= page.count || items.length >= max) return items;
  }
}

/** PUT one file as the multipart field `file`, reporting progress (0..1). XMLHttpRequest,
 * because fetch() cannot report upload progress. */
export function uploadFile(path, file, onProgress = () => {}) {
  return new Promise((resolve, reject) => {
    const xhr = new XMLHttpRequest();
    xhr.open('PUT', `${API}${path}`);
    xhr.setRequestHeader('Authorization', `Bearer ${getToken()}`);
    xhr.setRequestHeader('Accept', 'application/json');
    xhr.upload.onprogress = (event) => {
      if (event.lengthComputable) onProgress(event.loaded / event.total);
    };
    xhr.onerror = () => reject(new ApiError(0, 'file', 'the upload was interrupted'));
    xhr.onload = async () => {
      const response = new Response(xhr.responseText || null, {
        status: xhr.status,
        statusText: xhr.statusText,
        headers: { 'Content-Type': xhr.getResponseHeader('Content-Type') ?? 'text/plain' },
      });
      if (xhr.status >= 200 && xhr.status < 300) {
        onProgress(1);
        resolve(await response.json());
        return;
      }
      if (xhr.status === 401) signedOut();
      reject(await errorFrom(response));
    };
    const form = new FormData();
    form.append('file', file, file.name);
    xhr.send(form);
  });
}

function filenameFrom(response, fallback) {
  const header = response.headers.get('Content-Disposition') ?? '';
  const star = /filename\*=UTF-8''([^;]+)/i.exec(header);
  if (star) return decodeURIComponent(star[1]);
  const plain = /filename="?([^";]+)"?/i.exec(header);
  return plain ? plain[1] : fallback;
}

/** Download an API file with the token (a plain link cannot send it): fetch it, then save
 * it through a temporary object URL. */
export async function download(path, fallbackName) {
  const response = await request(path, { headers: { Accept: '*/*' } });
  const blob = await response.blob();
  const url = URL.createObjectURL(blob);
  const link = document.createElement('a');
  link.href = url;
  link.download = filenameFrom(response, fallbackName);
  document.body.append(link);
  link.click();
  link.remove();
  setTimeout(() => URL.revokeObjectURL(url), 60_000);
  return link.download;
}
