"""The zenoh bus between vehicle processes: config, key layout, codecs, liveliness."""
