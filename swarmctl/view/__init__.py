"""The live ground view in the browser: snapshot (pure), server, live and replay sources."""
