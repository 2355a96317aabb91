//! The CLI's HTTP client: a plain `GET` over hyper (the HTTP stack the service already builds),
//! which reads fixed-length and chunked answers alike.

use http_body_util::BodyExt;
use hyper_util::rt::TokioIo;

/// `GET url` (`http://host:port/path`): the status and the body as text.
pub fn get(url: &str) -> Result<(u16, String), String> {
    let uri: hyper::Uri = url.parse().map_err(|e| format!("bad URL {url}: {e}"))?;
    let authority = uri.authority().ok_or_else(|| format!("no host in {url}"))?.to_string();
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(|e| format!("cannot start the network runtime: {e}"))?;
    runtime.block_on(async {
        let stream = tokio::net::TcpStream::connect(&authority)
            .await
            .map_err(|e| format!("cannot connect to {authority}: {e}"))?;
        let (mut sender, connection) = hyper::client::conn::http1::handshake(TokioIo::new(stream))
            .await
            .map_err(|e| format!("cannot talk HTTP to {authority}: {e}"))?;
        tokio::spawn(connection);
        let request = hyper::Request::get(uri.path_and_query().map_or("/", |p| p.as_str()))
            .header(hyper::header::HOST, &authority)
            .body(http_body_util::Empty::<hyper::body::Bytes>::new())
            .map_err(|e| format!("cannot build the request: {e}"))?;
        let response =
            tokio::time::timeout(std::time::Duration::from_secs(30), sender.send_request(request))
                .await
                .map_err(|_| format!("{authority} did not answer within 30 s"))?
                .map_err(|e| format!("GET {url}: {e}"))?;
        let status = response.status().as_u16();
        let body = response
            .into_body()
            .collect()
            .await
            .map_err(|e| format!("cannot read the answer of {url}: {e}"))?
            .to_bytes();
        Ok((status, String::from_utf8_lossy(&body).into_owned()))
    })
}
