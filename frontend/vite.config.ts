import { defineConfig } from "vitest/config";

// The API (backend/app.py) serves dist/index.html for the page routes and dist/assets/* as
// static files, so the build uses absolute /assets/ URLs.
export default defineConfig({
  base: "/",
  build: {
    outDir: "dist",
    assetsDir: "assets",
    emptyOutDir: true,
    sourcemap: false,
    chunkSizeWarningLimit: 900,
  },
  server: {
    // `npm run dev` proxies the API to a `vispro serve` on port 8000
    proxy: { "/api": "http://127.0.0.1:8000", "/media": "http://127.0.0.1:8000" },
  },
  test: {
    environment: "jsdom",
    include: ["tests/**/*.test.ts"],
  },
});
