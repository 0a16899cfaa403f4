# rubi_proto: generated messages and gRPC stubs for every .proto under rubi/v1.
# One library, so the generated code compiles once. Headers are included as
# "rubi/v1/<name>.pb.h" / "rubi/v1/<name>.grpc.pb.h".
file(GLOB RUBI_PROTO_FILES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/rubi/v1/*.proto)
set(RUBI_PROTO_GEN ${CMAKE_CURRENT_BINARY_DIR}/gen)
file(MAKE_DIRECTORY ${RUBI_PROTO_GEN})

set(RUBI_PROTO_SRCS)
foreach(proto ${RUBI_PROTO_FILES})
  get_filename_component(name ${proto} NAME_WE)
  set(out ${RUBI_PROTO_GEN}/rubi/v1/${name})
  add_custom_command(
    OUTPUT ${out}.pb.cc ${out}.pb.h ${out}.grpc.pb.cc ${out}.grpc.pb.h
    COMMAND protobuf::protoc
      -I ${CMAKE_CURRENT_SOURCE_DIR}
      --cpp_out ${RUBI_PROTO_GEN}
      --grpc_out ${RUBI_PROTO_GEN}
      --plugin=protoc-gen-grpc=$<TARGET_FILE:gRPC::grpc_cpp_plugin>
      ${proto}
    DEPENDS ${proto} protobuf::protoc gRPC::grpc_cpp_plugin
    COMMENT "protoc ${name}.proto"
    VERBATIM)
  list(APPEND RUBI_PROTO_SRCS ${out}.pb.cc ${out}.grpc.pb.cc)
endforeach()

add_library(rubi_proto STATIC ${RUBI_PROTO_SRCS})
target_link_libraries(rubi_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)
target_include_directories(rubi_proto SYSTEM PUBLIC ${RUBI_PROTO_GEN})
# Generated code is not ours to warn about.
target_compile_options(rubi_proto PRIVATE -w)
