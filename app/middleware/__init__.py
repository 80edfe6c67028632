"""What wraps every request: request ids, logs and metrics, body limits, load shedding, CORS
on the photo route and the security headers."""
