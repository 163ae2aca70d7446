export function renderHome(app: HTMLElement): void {
  app.innerHTML = `
    <main id="main" class="page">
      <h1>vispro</h1>
      <p>Visual prosody studies: two animated faces, one voice, your judgement.</p>
      <p>If you were invited to a study, please use the link you received.</p>
      <p><a class="btn" href="/studio">Experimenter studio</a></p>
    </main>`;
}
