"""The app shell: security headers, OpenAPI, the built frontend."""

from __future__ import annotations

from fastapi.testclient import TestClient

from backend.app import create_app


def test_security_headers_and_openapi(client):
    resp = client.get("/api/openapi.json")
    assert resp.status_code == 200
    paths = resp.json()["paths"]
    assert "/api/sessions/{token}/ballots" in paths and "/api/studies/{slug}/sessions" in paths
    csp = resp.headers["content-security-policy"]
    assert "default-src 'self'" in csp and "frame-ancestors 'none'" in csp
    assert resp.headers["x-content-type-options"] == "nosniff"
    assert resp.headers["referrer-policy"] == "no-referrer"
    missing = client.get("/api/no/such/route")
    assert missing.status_code == 404 and missing.json()["code"] == "not_found"


def test_serves_the_built_frontend(settings, tmp_path):
    dist = tmp_path / "dist"
    (dist / "assets").mkdir(parents=True)
    (dist / "index.html").write_text("<!doctype html><title>vispro</title>")
    (dist / "assets" / "app.js").write_text("console.log(1)")
    app = create_app(settings, frontend_dist=dist)
    with TestClient(app) as c:
        for page in ("/", "/study/demo", "/s/sometoken", "/studio/studies/3"):
            resp = c.get(page)
            assert resp.status_code == 200 and "<title>vispro" in resp.text, page
        assert c.get("/assets/app.js").text == "console.log(1)"
        assert c.get("/elsewhere").status_code == 404
        assert c.get("/api/health").json() == {"status": "ok"}
    app.state.engine.dispose()
