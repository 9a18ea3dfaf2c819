# The gRPC-Web wire format (server/web/grpc_web.h); the HTTP port itself is
# tested against a real relightd by tests/service/grpc_web_test.py.
relight_test(web_grpc_web_test grpc_web_test.cc LIBS relight_web)
