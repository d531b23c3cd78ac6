"""The web dashboard: a static front end (services/dashboard/web, built into static/) that
the API process serves at `/`, and that reads everything through the public REST API."""
