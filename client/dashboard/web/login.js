'use strict';
const $ = id => document.getElementById(id);
async function signIn(ev, body, clear) {
  ev.preventDefault();
  $('login-error').textContent = '';
  try {
    const r = await fetch('/api/login', {method: 'POST', credentials: 'same-origin',
                                         headers: {'Content-Type': 'application/json'},
                                         body: JSON.stringify(body)});
    let answer = {};
    try { answer = await r.json(); } catch (e) { /* not JSON */ }
    if (!r.ok) throw new Error((answer.code || r.status) + ': ' + (answer.error || r.statusText));
    clear.forEach(id => { $(id).value = ''; });
    location.reload();  // the same URL, now with a session: the dashboard
  } catch (e) {
    $('login-error').textContent = e.message;
    document.body.dataset.ready = 'error';
  }
}
$('login-form').addEventListener('submit', ev =>
  signIn(ev, {token: $('token').value.trim()}, ['token']));
if (document.body.dataset.password === 'on') {
  $('password-form').hidden = false;
  $('password-form').addEventListener('submit', ev =>
    signIn(ev, {username: $('username').value, password: $('password').value}, ['password']));
}
document.body.dataset.ready = 'login';
