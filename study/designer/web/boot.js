// The designer page as shipped: designer.html loads this module, which starts the designer with its defaults.

import { startDesigner } from "./designer.js";

startDesigner();
