"""ZeroMQ bridge: the message schema and the Python service framework and client."""
