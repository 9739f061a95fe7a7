"""From a spec to a closed-loop system: realizations, controllers, interconnection."""
