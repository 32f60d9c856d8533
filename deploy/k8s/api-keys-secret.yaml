# The API keys of a server exposed beyond the cluster (--api-keys, PARGCN_API_KEYS): one key a
# line under `keys`. Create it from a file instead of committing keys:
#   kubectl create secret generic pargcn-api-keys --from-file=keys=KEYFILE
# then uncomment PARGCN_API_KEYS, the volume and the mount in deployment.yaml. The server
# rereads the file when the Secret changes (the kubelet updates the mount).
apiVersion: v1
kind: Secret
metadata:
  name: pargcn-api-keys
  labels: {app: pargcn}
type: Opaque
stringData:
  keys: |
    # replace-me: one key a line
