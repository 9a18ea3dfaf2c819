#include "server/web/grpc_web.h"

#include <gtest/gtest.h>

#include <string>

namespace relight::web {
namespace {

using namespace std::string_literals;

TEST(GrpcWebTest, ContentTypes) {
  EXPECT_EQ(ParseContentType("application/grpc-web"), WebEncoding::kBinary);
  EXPECT_EQ(ParseContentType("application/grpc-web+proto"), WebEncoding::kBinary);
  EXPECT_EQ(ParseContentType("Application/GRPC-Web+proto; charset=x"), WebEncoding::kBinary);
  EXPECT_EQ(ParseContentType("application/grpc-web-text"), WebEncoding::kText);
  EXPECT_EQ(ParseContentType("application/grpc-web-text+proto"), WebEncoding::kText);
  EXPECT_FALSE(ParseContentType("application/grpc-web+json"));
  EXPECT_FALSE(ParseContentType("application/grpc"));
  EXPECT_FALSE(ParseContentType(""));
}

TEST(GrpcWebTest, FramesAreFlagLengthPayload) {
  EXPECT_EQ(EncodeFrame(kDataFrame, "abc"), "\x00\x00\x00\x00\x03"s + "abc");
  EXPECT_EQ(EncodeFrame(kDataFrame, ""), "\x00\x00\x00\x00\x00"s);
  const std::string big(0x010203, 'x');
  EXPECT_EQ(EncodeFrame(kDataFrame, big).substr(0, 5), "\x00\x00\x01\x02\x03"s);
  EXPECT_EQ(TrailerFrame(0, ""), "\x80\x00\x00\x00\x10"s + "grpc-status: 0\r\n");
  EXPECT_EQ(TrailerFrame(5, "no scene 100%\n"),
            "\x80\x00\x00\x00\x32"s + "grpc-status: 5\r\ngrpc-message: no scene 100%25%0A\r\n");
}

TEST(GrpcWebTest, ParseFramesChecksEveryLength) {
  std::string error;
  bool too_large = false;
  const std::string two = EncodeFrame(kDataFrame, "ab") + EncodeFrame(kTrailerFrame, "c");
  const auto frames = ParseFrames(two, 100, &error, &too_large);
  ASSERT_TRUE(frames);
  ASSERT_EQ(frames->size(), 2u);
  EXPECT_EQ((*frames)[0].payload, "ab");
  EXPECT_EQ((*frames)[1].flag, kTrailerFrame);
  EXPECT_TRUE(ParseFrames("", 100, &error, &too_large)->empty());

  EXPECT_FALSE(ParseFrames("\x00\x00"s, 100, &error, &too_large));
  EXPECT_NE(error.find("truncated frame header"), std::string::npos) << error;
  EXPECT_FALSE(too_large);
  EXPECT_FALSE(ParseFrames("\x00\x00\x00\x00\x10"s + "abc", 100, &error, &too_large));
  EXPECT_NE(error.find("declares 16 bytes, 3 follow"), std::string::npos) << error;
  EXPECT_FALSE(too_large);
  // A huge declared length is refused as too large, before its bytes.
  EXPECT_FALSE(ParseFrames("\x00\xff\xff\xff\xff"s, 100, &error, &too_large));
  EXPECT_TRUE(too_large);
  EXPECT_FALSE(
      ParseFrames(EncodeFrame(kDataFrame, std::string(101, 'x')), 100, &error, &too_large));
  EXPECT_TRUE(too_large);
  EXPECT_TRUE(ParseFrames(EncodeFrame(kDataFrame, std::string(100, 'x')), 100, &error, &too_large));
}

TEST(GrpcWebTest, ParseFramesSplitsABufferedStreamWithoutCopying) {
  // A buffered client stream: header and chunks in one body, an empty message
  // among them.
  const std::string body = EncodeFrame(kDataFrame, "header") + EncodeFrame(kDataFrame, "") +
                           EncodeFrame(kDataFrame, std::string(300, 'c'));
  std::string error;
  bool too_large = false;
  const auto frames = ParseFrames(body, 300, &error, &too_large);
  ASSERT_TRUE(frames) << error;
  ASSERT_EQ(frames->size(), 3u);
  EXPECT_EQ((*frames)[0].payload, "header");
  EXPECT_EQ((*frames)[0].payload.data(), body.data() + kFrameHeaderBytes);  // a view
  EXPECT_TRUE((*frames)[1].payload.empty());
  EXPECT_EQ((*frames)[1].payload.data(), body.data() + 2 * kFrameHeaderBytes + 6);
  EXPECT_EQ((*frames)[2].payload, std::string(300, 'c'));
  // Each frame is bounded on its own, not the body.
  EXPECT_FALSE(ParseFrames(body, 299, &error, &too_large));
  EXPECT_TRUE(too_large);
}

TEST(GrpcWebTest, RequestFramesPerMethodKind) {
  const Frame data{kDataFrame, "m"};
  // Unary and server streaming: exactly one message.
  EXPECT_EQ(CheckRequestFrames({data}, false), "");
  EXPECT_EQ(CheckRequestFrames({}, false), "expected one request message, got 0 frame(s)");
  EXPECT_EQ(CheckRequestFrames({data, data}, false),
            "expected one request message, got 2 frame(s)");
  // Client streaming: any number, none included.
  EXPECT_EQ(CheckRequestFrames({data}, true), "");
  EXPECT_EQ(CheckRequestFrames({data, data, data}, true), "");
  EXPECT_EQ(CheckRequestFrames({}, true), "");
  // Only plain message frames, whatever the method.
  for (const bool streaming : {false, true}) {
    EXPECT_EQ(CheckRequestFrames({data, {kCompressedFlag, "z"}}, streaming),
              "compressed messages are not accepted");
    EXPECT_EQ(CheckRequestFrames({{kTrailerFrame, "t"}}, streaming),
              "request frame 0 has flag 0x80: only message frames are accepted");
    EXPECT_EQ(CheckRequestFrames({data, {0x40, "?"}}, streaming),
              "request frame 1 has flag 0x40: only message frames are accepted");
  }
}

TEST(GrpcWebTest, Base64RoundTripsAndConcatenatedSegments) {
  for (const std::string& s :
       {""s, "f"s, "fo"s, "foo"s, "foob"s, "fooba"s, "foobar"s, "\x00\xff\x80\x7f"s}) {
    EXPECT_EQ(Base64Decode(Base64Encode(s)), s) << s;
  }
  EXPECT_EQ(Base64Encode("foobar"), "Zm9vYmFy");
  EXPECT_EQ(Base64Encode("fo"), "Zm8=");
  // One padded segment per frame, as grpc-web-text clients may send.
  EXPECT_EQ(Base64Decode("Zm8=YmE=cg=="), "fobar");
  EXPECT_FALSE(Base64Decode("Zm8"));         // length
  EXPECT_FALSE(Base64Decode("Zm!="));        // alphabet
  EXPECT_FALSE(Base64Decode("Z==="));        // padding too early
  EXPECT_FALSE(Base64Decode("Zm=v"));        // data after padding
  EXPECT_FALSE(Base64Decode("Zm9v\nYmFy"));  // no whitespace
}

TEST(GrpcWebTest, PercentEncoding) {
  EXPECT_EQ(PercentEncode("plain text: ok"), "plain text: ok");
  EXPECT_EQ(PercentEncode("50% \xc3\xa9\r\n"), "50%25 %C3%A9%0D%0A");
  EXPECT_EQ(PercentDecode(PercentEncode("50% \xc3\xa9\r\n")), "50% \xc3\xa9\r\n");
}

TEST(GrpcWebTest, GrpcTimeout) {
  EXPECT_EQ(ParseGrpcTimeout("10S"), std::chrono::seconds(10));
  EXPECT_EQ(ParseGrpcTimeout("250m"), std::chrono::milliseconds(250));
  EXPECT_EQ(ParseGrpcTimeout("1H"), std::chrono::hours(1));
  EXPECT_EQ(ParseGrpcTimeout("7n"), std::chrono::nanoseconds(7));
  EXPECT_FALSE(ParseGrpcTimeout("S"));
  EXPECT_FALSE(ParseGrpcTimeout("10x"));
  EXPECT_FALSE(ParseGrpcTimeout("123456789S"));  // 9 digits: more than 8
  EXPECT_FALSE(ParseGrpcTimeout("-1S"));
}

}  // namespace
}  // namespace relight::web
