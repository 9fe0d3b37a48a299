// surfcast-player: open() and catalog(), and the <surfcast-player> element, defined as this
// module loads (so an element made right after the import is one already).

export { catalog, open } from './surfcast.js';
import './element.js';
