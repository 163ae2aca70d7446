/**
 * Client-side routing by location.pathname. The API (backend/app.py) serves index.html for
 * /, /study/{slug}, /s/{token} and /studio/..., and the built assets under /assets.
 */

import "./ui/style.css";

const app = document.getElementById("app")!;

async function route(): Promise<void> {
  const path = window.location.pathname.replace(/\/+$/, "") || "/";
  let m: RegExpMatchArray | null;
  if ((m = path.match(/^\/study\/([^/]+)$/))) {
    const { startSurvey } = await import("./survey/survey");
    await startSurvey(app, { slug: decodeURIComponent(m[1]) });
  } else if ((m = path.match(/^\/s\/([^/]+)$/))) {
    const { startSurvey } = await import("./survey/survey");
    await startSurvey(app, { token: decodeURIComponent(m[1]) });
  } else if (path === "/studio" || path.startsWith("/studio/")) {
    const { startStudio } = await import("./studio/studio");
    await startStudio(app, path);
  } else if (path === "/preview") {
    const { startPreview } = await import("./player/preview");
    await startPreview(app);
  } else {
    const { renderHome } = await import("./ui/home");
    renderHome(app);
  }
}

void route();
