"""The test suite; ``tests.support`` holds the helpers the tests and the campaign (``tests.soak``)
share: the service, simulated vehicles and PostgreSQL servers started on loopback."""
