// Relative URLs, so the built page can be served from any folder of a site.
export default { base: './', build: { target: 'es2022' } };
